"""Dynamics models (``configs/dynamics/``): ``none``, ``pd`` (meta-PD, eq. 7 + forward dynamics eq. 1) and
``pd_inertia_bias`` (adds the learned symmetric bias M^b to M^-1, eq. 9).

The network heads (PD gains, inertia bias, contacts, forces, Jacobian) live in OSDNet; this module owns
the physics: learnable gain ceilings, Pinocchio priors, contact forces (eq. 8), clamps and integration.
Every choice the paper leaves open is a constructor argument (see ``configs/dynamics/pd.yaml``).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from osdbench.core import state
from osdbench.plumbing.registry import DYNAMICS

from .character import Character
from .rigid_body import PriorsPool, contact_jacobians


def matvec(a: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(..., n, m) matrices times (..., m) vectors -> (..., n), as a broadcast product and sum (three
    dispatched ops; ``(a @ x[..., None])[..., 0]`` takes twice as many at batch 1)."""
    return (a * x.unsqueeze(-2)).sum(-1)


_NUMPY_DTYPES = {torch.float32: np.float32, torch.float64: np.float64, torch.float16: np.float16}


def _host_float64(x: torch.Tensor) -> np.ndarray:
    """A tensor as a float64 numpy array on the host (on a CPU: a numpy cast of a view, no torch op)."""
    x = x.detach()
    if x.device.type == "cpu" and x.dtype in _NUMPY_DTYPES:
        return x.numpy().astype(np.float64)
    return x.to("cpu", torch.float64).numpy()


@DYNAMICS.register("none")
class NoDynamics(nn.Module):
    """Kinematics-only rows: no simulation."""

    simulates = False
    inertia_bias = False

    def __init__(self, **_):
        super().__init__()


@DYNAMICS.register("pd")
class PDDynamics(nn.Module):
    """Meta-PD controller and forward dynamics on the proxy character.

    Per frame (B batched sequences), with the PD acceleration ``a = kp * (q_target - q_pred) - kd * qd``
    (eq. 7; damping enters with a minus sign, see README):

    ``joint_control: authors`` (default, the authors' ``main.py``) -- forward dynamics of the whole body
    with forces per unit mass scaled by the character's mass, clamped per group after the bias::

        qdd = (M^-1 + M^b) clamp(m_total (a + lam') - h),   lam' = lam - [both feet] (rho_l + rho_r) c lam

    (``c`` = the learnable double-support compensation ``grf_compensation``, init 0.15; the network's foot
    forces are accelerations, the vertical bias starting at 9.81) integrated in ``substeps`` half-steps
    whose PD error is re-evaluated against the sub-step's integrated pose (``substep_error:
    reevaluate``). h is evaluated at ``bias_velocity_scale`` x qd (the authors pass 0.1 qd to RBDL).
    This needs the authors' inertia convention (``character.inertia: authors``).

    ``joint_control: prescribed`` (ours, before parity) -- the joints follow ``a`` (their muscles supply the
    torque that takes), the root obeys the floating-base rows of the equation of motion (eq. 1)::

        M_rr qdd_r = clamp(M_rr a_r) + lam_r - h_r - M_rj a_j,      lam = sum_c J_c rho_c f_c  (eq. 8)
        qdd       += M^b (M qdd)                                   (inertia bias on M^-1, eq. 9)

    so contact forces and gravity move the body as a whole (M_rr is the 6x6 composite inertia).

    ``joint_control: torque`` -- full forward dynamics, the PD force alone clamped::

        qdd = ((M + eps I)^-1 + M^b) (clamp(S a) + lam - h),   S = M(q) or the total mass (torque_scaling)

    With the shape-derived inertias (toes, hands ~1e-4 kg m^2) free joints, ground forces and a
    ``total_mass * tau`` scaling give accelerations of 1e3-1e6 rad/s^2 and explicit integration diverges.
    Velocity: ``qd += qdd dt / substeps``, ``substeps`` times (eq. 10).
    """

    simulates = True

    def __init__(self, inertia_bias: bool = False, substeps: int = 2, quat_mode: str = "exp",
                 kp_ceiling=(30.0, 14.0, 1.9), kd_ceiling=(1.5, 0.1, 0.05), gain_temperature: float = 1.0,
                 learn_ceilings: bool = True, force_clamp=(1500.0, 500.0, 100.0),
                 joint_control: str = "prescribed", torque_scaling: str = "mass_matrix",
                 contact_jacobian: str = "predicted",
                 rotation_reset: float = 1.6, mass_regularization: float = 1e-4, prior_threads: int = 1,
                 velocity_limit: float = 50.0, character: Character | None = None, character_inertia: str = "authors",
                 grf_compensation: float = 0.15, bias_velocity_scale: float = 1.0, substep_error: str = "fixed",
                 reset_mode: str = "ours", name: str = "pd"):
        super().__init__()
        if contact_jacobian not in ("predicted", "pinocchio"):
            raise ValueError(f"dynamics.contact_jacobian must be 'predicted' or 'pinocchio', got {contact_jacobian!r}")
        if substeps < 1:
            raise ValueError(f"dynamics.substeps must be >= 1, got {substeps}")
        self.inertia_bias = bool(inertia_bias)
        self.substeps = int(substeps)
        self.quat_mode = quat_mode
        self.temperature = float(gain_temperature)
        if torque_scaling not in ("mass_matrix", "total_mass"):
            raise ValueError(f"dynamics.torque_scaling must be 'mass_matrix' or 'total_mass', got {torque_scaling!r}")
        self.torque_scaling = torque_scaling
        if joint_control not in ("authors", "prescribed", "torque"):
            raise ValueError(f"dynamics.joint_control must be authors, prescribed or torque, got {joint_control!r}")
        if substep_error not in ("reevaluate", "fixed"):
            raise ValueError(f"dynamics.substep_error must be 'reevaluate' or 'fixed', got {substep_error!r}")
        if reset_mode not in ("authors", "ours"):
            raise ValueError(f"dynamics.reset_mode must be 'authors' or 'ours', got {reset_mode!r}")
        self.joint_control = joint_control
        self.substep_error = substep_error
        self.reset_mode = reset_mode
        self.bias_velocity_scale = float(bias_velocity_scale)
        #: network foot forces are accelerations (scaled by the mass inside the clamp) in the authors' form
        self.force_per_unit_mass = joint_control == "authors"
        self.grf_compensation = nn.Parameter(torch.tensor(float(grf_compensation)),
                                             requires_grad=joint_control == "authors")
        self.contact_jacobian = contact_jacobian
        self.rotation_reset = float(rotation_reset)
        self.eps = float(mass_regularization)
        self.velocity_limit = float(velocity_limit)
        self.character = character or Character(inertia=character_inertia)
        self.total_mass = self.character.total_mass
        # (M + eps I)^-1 from Pinocchio with the other priors, for the forms that apply it
        self.priors_pool = PriorsPool(self.character, n_threads=prior_threads,
                                      inverse_regularization=None if joint_control == "prescribed" else self.eps)
        group = state.tangent_group_index()
        self.register_buffer("group", group, persistent=False)
        # each tangent entry's ceiling in cat([kp ceilings, kd ceilings]), for [kp (66), kd (66)] side by side
        self.register_buffer("_group2", torch.cat([group, group + len(kp_ceiling)]), persistent=False)
        self.log_kp_ceiling = nn.Parameter(torch.log(torch.tensor(list(kp_ceiling), dtype=torch.float32)),
                                           requires_grad=learn_ceilings)
        self.log_kd_ceiling = nn.Parameter(torch.log(torch.tensor(list(kd_ceiling), dtype=torch.float32)),
                                           requires_grad=learn_ceilings)
        self._regularizer = self.eps * torch.eye(state.QD_DIM)  # eps I, added to M before inversion
        self.register_buffer("force_limit", torch.tensor(list(force_clamp), dtype=torch.float32)[group],
                             persistent=False)

    # ---- priors (detached, Pinocchio; opaque to torch.compile) ----------------------------------
    @torch.compiler.disable
    def host_state(self, q: torch.Tensor, qd: torch.Tensor):
        """(q (B, 67), qd (B, 66)) as float64 numpy on the host, with q's dtype and device: the one
        device-to-host copy per step (on a GPU it waits for the kernels that produced q and qd)."""
        return _host_float64(q), _host_float64(qd), q.dtype, q.device

    @torch.compiler.disable
    def priors(self, host) -> tuple[torch.Tensor, torch.Tensor]:
        """M (B, 66, 66) and h (B, 66) from Pinocchio for a :meth:`host_state`, as detached tensors like q."""
        return self._to_torch(self.priors_pool.priors(host[0], host[1] * self.bias_velocity_scale, inverse=False)[:2],
                              host)

    @torch.compiler.disable
    def step_priors(self, host) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """What one step needs from Pinocchio, from one pass: M (B, 66, 66), h (B, 66), the world centre of
        mass (B, 3) and ``(M + eps I)^-1`` (B, 66, 66) (None for ``joint_control: prescribed``, which
        solves the root rows instead), as detached tensors like q.

        Pure CPU work: called after the step's network kernels are queued, it overlaps them on a GPU.
        """
        m, h, com, m_inv = self.priors_pool.priors(host[0], host[1] * self.bias_velocity_scale)
        return (*self._to_torch((m, h, com), host), None if m_inv is None else self._to_torch((m_inv,), host)[0])

    @staticmethod
    def _to_torch(arrays, host) -> tuple[torch.Tensor, ...]:
        # the cast in numpy where numpy has the dtype (no torch op on a CPU), then to the device if needed
        dtype, device = host[2], host[3]
        np_dtype = _NUMPY_DTYPES.get(dtype)
        if np_dtype is None:
            return tuple(torch.from_numpy(x).to(device=device, dtype=dtype) for x in arrays)
        return tuple(torch.from_numpy(x.astype(np_dtype, copy=False)).to(device) for x in arrays)

    @torch.compiler.disable
    def foot_jacobians(self, q: torch.Tensor) -> torch.Tensor:
        """(B, 2, 66, 3) transposed linear Jacobians of the two 'foot' contact points (Pinocchio)."""
        jac = contact_jacobians(self.character, q.detach())[:, :, 1]  # (B, 2, 3, 66): middle foot point
        return torch.as_tensor(np.swapaxes(jac, -1, -2), dtype=q.dtype, device=q.device)

    # ---- gains --------------------------------------------------------------------------------
    def gains(self, raw: torch.Tensor):
        """Raw PD-head outputs (B, 132) = [kp part, kd part] -> kp, kd (B, 66) each:
        ``ceiling_group * sigmoid(x / T)``."""
        ceilings = torch.cat([self.log_kp_ceiling, self.log_kd_ceiling]).exp().index_select(-1, self._group2)
        gains = ceilings.to(raw) * torch.sigmoid(raw if self.temperature == 1.0 else raw / self.temperature)
        return gains[:, : state.QD_DIM], gains[:, state.QD_DIM:]

    # ---- contacts -------------------------------------------------------------------------------
    def contact_force(self, jac: torch.Tensor, rho: torch.Tensor, force: torch.Tensor) -> torch.Tensor:
        """Generalized contact force (B, 66) from Jacobians (B, 2, 66, 3), contact probabilities (B, 2) and
        foot forces (B, 2, 3) (eq. 8); the authors' form removes the double-support share ``c (rho_l +
        rho_r)`` when both feet are down (rho > 0.5)."""
        # sum over feet c and axes k of J[b, c, d, k] rho[b, c] f[b, c, k] (a broadcast product: at batch 1 fewer
        # dispatched ops than einsum's permute / reshape / bmm)
        lam = (jac * (rho.unsqueeze(-1) * force).unsqueeze(-2)).sum((1, 3))
        if self.joint_control == "authors":
            both = (rho > 0.5).all(-1, keepdim=True).to(lam.dtype)
            lam = lam * (1.0 - both * rho.sum(-1, keepdim=True) * self.grf_compensation.to(lam.dtype))
        return lam

    # ---- one velocity update ------------------------------------------------------------------
    def _clamp(self, f, part=slice(None)):
        limit = state.constant_like(self.force_limit, f)
        if part != slice(None):
            limit = limit[part]
        return f.clamp(-limit, limit)

    def inverse_inertia(self, m, m_bias, m_inv=None):
        """(M + eps I)^-1 + M^b (B, 66, 66) for the full forward-dynamics forms; None for ``prescribed``.
        ``m_inv``: (M + eps I)^-1 when known (:meth:`step_priors`), else by a Cholesky factorisation of m."""
        if self.joint_control == "prescribed":
            return None
        if m_inv is None:
            m_inv = torch.cholesky_inverse(torch.linalg.cholesky(m + state.constant_like(self._regularizer, m)))
        return m_inv if m_bias is None else m_inv + m_bias

    def acceleration(self, err, qd, kp, kd, m, h, lam, m_bias, m_inv=None):
        """qdd (B, 66) for PD error err (B, 66) at velocity qd; m (B, 66, 66), h, lam (B, 66); m_inv from
        :meth:`inverse_inertia` (computed here when not given)."""
        a_pd = kp * err - kd * qd
        if m_inv is None:
            m_inv = self.inverse_inertia(m, m_bias)
        if self.joint_control == "authors":
            force = self._clamp(self.total_mass * (a_pd + lam) - h)
            return matvec(m_inv, force)
        if self.joint_control == "prescribed":
            # joints follow the PD acceleration (the muscles supply whatever torque that takes); the root
            # obeys the floating-base rows: M_rr qdd_r = clamp(M_rr a_r) + lam_r - h_r - M_rj qdd_j
            r, j = state.QD_ROOT, state.QD_JOINTS
            a_j = a_pd[:, j]
            m_rr = m[:, r, r]
            f_r = (self._clamp((m_rr @ a_pd[:, r, None]).squeeze(-1), r)
                   + lam[:, r] - h[:, r] - (m[:, r, j] @ a_j.unsqueeze(-1)).squeeze(-1))
            qdd = torch.cat([torch.linalg.solve(m_rr, f_r), a_j], -1)
            if m_bias is not None:  # eq. 9: (M^-1 + M^b) G with G = M qdd the net generalized force
                qdd = qdd + (m_bias @ (m @ qdd.unsqueeze(-1))).squeeze(-1)
            return qdd
        if self.torque_scaling == "mass_matrix":
            f_pd = (m @ a_pd.unsqueeze(-1)).squeeze(-1)
        else:
            f_pd = self.total_mass * a_pd
        return (m_inv @ (self._clamp(f_pd) + lam - h).unsqueeze(-1)).squeeze(-1)

    def velocity_update(self, q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt: float, end_pose: bool = True,
                        m_inv=None):
        """New velocity (B, 66), the mean acceleration (B, 66) over the frame and the pose (B, 67) the
        sub-steps reach from ``q_start`` (``end_pose=False``: the last sub-step's pose is not integrated --
        a fusing row never reads it -- and the third value is the pose before that sub-step).

        q_start, q_target (B, 67); qd, kp, kd, h, lam (B, 66); m (B, 66, 66); m_bias (B, 66, 66) or None;
        m_inv: (M + eps I)^-1 (B, 66, 66) from :meth:`step_priors`, or None (factorised here).
        ``substep_error: fixed`` -- the PD error of q_start is kept over the frame, damping re-evaluated per
        sub-step; ``reevaluate`` (the authors' half-steps) -- after each sub-step the pose is integrated by
        dt / substeps with the new velocity and the next error is taken against it.
        """
        err = state.difference(q_target, q_start)
        m_inv = self.inverse_inertia(m, m_bias, m_inv)  # M is fixed over the frame: invert it once
        q_s = q_start
        qdd_sum = None
        h_step = dt / self.substeps
        for i in range(self.substeps):
            if self.substep_error == "reevaluate" and i > 0:
                err = state.difference(q_target, q_s)
            qdd = self.acceleration(err, qd, kp, kd, m, h, lam, m_bias, m_inv)
            qd = (qd + qdd * h_step).clamp(-self.velocity_limit, self.velocity_limit)
            if self.substep_error == "reevaluate" and (end_pose or i < self.substeps - 1):
                q_s = state.integrate(q_s, qd, h_step, self.quat_mode)
            qdd_sum = qdd if qdd_sum is None else qdd_sum + qdd
        return qd, qdd_sum / self.substeps, q_s


@DYNAMICS.register("pd_inertia_bias")
class PDInertiaBiasDynamics(PDDynamics):
    def __init__(self, **kw):
        kw["inertia_bias"] = True
        kw.setdefault("name", "pd_inertia_bias")
        super().__init__(**kw)
