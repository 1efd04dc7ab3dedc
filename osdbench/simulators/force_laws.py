"""How the PD acceleration, contact forces and gravity become a generalized acceleration: one small class
per ``dynamics.control.joint_control``, chosen at construction (:func:`make_force_law`).

With the PD acceleration ``a = kp * err - kd * qd`` (paper eq. 7; damping enters with a minus sign):

``authors`` (default, the authors' ``main.py``) -- forward dynamics of the whole body with forces per unit
mass scaled by the character's mass, clamped per group after the bias::

    qdd = (M^-1 + M^b) clamp(m_total (a + lam') - h)

(the network's foot forces are accelerations, the vertical bias starting at 9.81; ``lam'`` after the
double-support compensation, ``contacts.py``). Needs the authors' inertia convention.

``prescribed`` (ours, before parity) -- the joints follow ``a`` (their muscles supply the torque that
takes), the root obeys the floating-base rows of the equation of motion (eq. 1)::

    M_rr qdd_r = clamp(M_rr a_r) + lam_r - h_r - M_rj a_j,      qdd += M^b (M qdd)   (eq. 9)

``torque`` -- full forward dynamics, the PD force alone clamped::

    qdd = ((M + eps I)^-1 + M^b) (clamp(S a) + lam - h),   S = M(q) or the total mass (``torque_scaling``)

With the shape-derived inertias (toes, hands ~1e-4 kg m^2) free joints, ground forces and a ``total_mass *
tau`` scaling give accelerations of 1e3-1e6 rad/s^2 and explicit integration diverges.
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench.core import state


def matvec(a: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """(..., n, m) matrices times (..., m) vectors -> (..., n), as a broadcast product and sum (three
    dispatched ops; ``(a @ x[..., None])[..., 0]`` takes twice as many at batch 1)."""
    return (a * x.unsqueeze(-2)).sum(-1)


class ForceLaw(nn.Module):
    """The shared parts: per-group force clamps (root translation / rotation / joints), the body's mass and
    the regulariser of M's inverse."""

    #: the law applies (M + eps I)^-1 (the priors compute it with M)
    needs_inverse = True
    #: the network's foot forces are accelerations (scaled by the mass inside the clamp)
    force_per_unit_mass = False
    #: the authors' double-support compensation applies (``contacts.py``)
    compensates_double_support = False

    def __init__(self, force_clamp, total_mass: float, mass_regularization: float):
        super().__init__()
        self.total_mass = float(total_mass)
        self.eps = float(mass_regularization)
        self.register_buffer("force_limit", torch.tensor(list(force_clamp), dtype=torch.float32)[
            state.tangent_group_index()], persistent=False)
        self._regularizer = self.eps * torch.eye(state.QD_DIM)  # eps I, added to M before inversion

    def clamp(self, f: torch.Tensor, part=slice(None)) -> torch.Tensor:
        limit = state.constant_like(self.force_limit, f)
        if part != slice(None):
            limit = limit[part]
        return f.clamp(-limit, limit)

    def inverse_inertia(self, m, m_bias, m_inv=None):
        """(M + eps I)^-1 + M^b (B, 66, 66); ``m_inv``: (M + eps I)^-1 when known (the priors), else by a
        Cholesky factorisation of m."""
        if m_inv is None:
            m_inv = torch.cholesky_inverse(torch.linalg.cholesky(m + state.constant_like(self._regularizer, m)))
        return m_inv if m_bias is None else m_inv + m_bias

    def acceleration(self, err, qd, kp, kd, m, h, lam, m_bias, m_inv=None) -> torch.Tensor:
        """qdd (B, 66) for PD error err (B, 66) at velocity qd; m (B, 66, 66), h, lam (B, 66); m_inv from
        :meth:`inverse_inertia` (computed here when not given)."""
        raise NotImplementedError


class AuthorsLaw(ForceLaw):
    force_per_unit_mass = True
    compensates_double_support = True

    def acceleration(self, err, qd, kp, kd, m, h, lam, m_bias, m_inv=None):
        a_pd = kp * err - kd * qd
        if m_inv is None:
            m_inv = self.inverse_inertia(m, m_bias)
        return matvec(m_inv, self.clamp(self.total_mass * (a_pd + lam) - h))


class PrescribedLaw(ForceLaw):
    needs_inverse = False

    def inverse_inertia(self, m, m_bias, m_inv=None):
        return None  # the root rows are solved instead

    def acceleration(self, err, qd, kp, kd, m, h, lam, m_bias, m_inv=None):
        a_pd = kp * err - kd * qd
        r, j = state.QD_ROOT, state.QD_JOINTS
        a_j = a_pd[:, j]
        m_rr = m[:, r, r]
        f_r = (self.clamp((m_rr @ a_pd[:, r, None]).squeeze(-1), r)
               + lam[:, r] - h[:, r] - (m[:, r, j] @ a_j.unsqueeze(-1)).squeeze(-1))
        qdd = torch.cat([torch.linalg.solve(m_rr, f_r), a_j], -1)
        if m_bias is not None:  # eq. 9: (M^-1 + M^b) G with G = M qdd the net generalized force
            qdd = qdd + (m_bias @ (m @ qdd.unsqueeze(-1))).squeeze(-1)
        return qdd


class TorqueLaw(ForceLaw):
    def __init__(self, force_clamp, total_mass: float, mass_regularization: float, torque_scaling: str):
        super().__init__(force_clamp, total_mass, mass_regularization)
        self.torque_scaling = torque_scaling

    def acceleration(self, err, qd, kp, kd, m, h, lam, m_bias, m_inv=None):
        a_pd = kp * err - kd * qd
        if m_inv is None:
            m_inv = self.inverse_inertia(m, m_bias)
        if self.torque_scaling == "mass_matrix":
            f_pd = (m @ a_pd.unsqueeze(-1)).squeeze(-1)
        else:
            f_pd = self.total_mass * a_pd
        return (m_inv @ (self.clamp(f_pd) + lam - h).unsqueeze(-1)).squeeze(-1)


def make_force_law(joint_control: str, torque_scaling: str, force_clamp, total_mass: float,
                   mass_regularization: float) -> ForceLaw:
    """The law of ``dynamics.control`` (``torque_scaling`` is read by ``joint_control: torque`` only)."""
    if joint_control == "torque":
        return TorqueLaw(force_clamp, total_mass, mass_regularization, torque_scaling)
    law = {"authors": AuthorsLaw, "prescribed": PrescribedLaw}[joint_control]
    return law(force_clamp, total_mass, mass_regularization)
