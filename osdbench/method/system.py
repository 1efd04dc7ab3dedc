"""The OSDCap closed loop as one step function, used by training, evaluation and the online API.

One frame t -> t+1 for B sequences at once (paper eq. 3-10)::

    q_{t+1|t}   = integrate(q_{t|t}, qd_t, dt)                                  predict (eq. 4)
    M, h        = Pinocchio priors at (q_{t|t}, qd_t)       (detached; after the network if it does not read M)
    OSDNet      -> PD gains, inertia bias, contacts, forces, Jacobian, embedding
    K           = filter.gain(features of eq. 5, embedding)                     (fusing filters)
    q_{t+1|t+1} = q_{t+1|t} + K (C q_hat_{t+1} - H q_{t+1|t})                   update (eq. 3)
    qd_{t+1}    = PD torque + contact forces -> forward dynamics -> velocity    (eq. 7-10)

Without a fusing filter (PD-only rows) the PD target is the (pre-filtered) observation and the output
is the simulated prediction. Without dynamics the output is the pre-filtered observation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from omegaconf import OmegaConf
from torch import nn

import osdbench.filters  # noqa: F401  (registers the filters)
import osdbench.simulators  # noqa: F401  (registers the dynamics)
from osdbench.core import features, state
from osdbench.speed import symmetric_fold
from osdbench.method.model import OSDNet
from osdbench.plumbing.registry import DYNAMICS, FILTERS
from osdbench.simulators.kinematics import ForwardKinematics
from osdbench.simulators.dynamics import matvec
from osdbench.simulators.rigid_body import contact_jacobians
from osdbench.core.skeleton import CONTACT_KEYPOINTS

FOOT_POINTS = tuple(k for foot in CONTACT_KEYPOINTS for k in foot)


class ConfigurationError(ValueError):
    pass


@dataclass
class LoopState:
    """What the loop carries between frames (all (B, ...))."""

    q: torch.Tensor          # q_{t|t} (B, 67)
    qd: torch.Tensor         # qd_t (B, 66)
    q_prev: torch.Tensor     # q_{t-1|t-1}
    q_prior: torch.Tensor    # q_{t|t-1}
    feet: torch.Tensor       # foot points of q_{t|t} (B, 6, 3)
    gain_state: Any = None
    t: torch.Tensor | int = 0  # loop step, a 0-dim long tensor (a tensor so torch.compile does not specialise on it)
    obs_lp: torch.Tensor | None = None  # the complementary low-passed observation of frame t (B, 67)
    contacts: torch.Tensor | None = None         # contact probabilities of the last step (B, 2)
    last_obs_diff: torch.Tensor | None = None    # observation - q of the last step (B, 67) (authors' gain input)
    last_innovation: torch.Tensor | None = None  # innovation of the last step (B, 67)


class OSDSystem(nn.Module):
    """Filter + dynamics + OSDNet + FK for one ablation row, built from the root config."""

    def __init__(self, cfg):
        super().__init__()
        self.dt = 1.0 / float(cfg.dataset.fps)
        fcfg = OmegaConf.to_container(cfg.filter, resolve=True)
        dcfg = OmegaConf.to_container(cfg.dynamics, resolve=True)
        if dcfg["name"] != "none":
            dcfg["character_inertia"] = str(cfg.get("character", {}).get("inertia", "authors"))
        mcfg = cfg.model
        self.dynamics = DYNAMICS.build(dcfg)
        # what the networks read (osdbench/core/features.py) and how the innovation is formed and applied
        self.state_input = features.check_form(str(mcfg.get("state_input", "authors")), "model.state_input")
        self.gain_input = features.check_form(str(fcfg.pop("gain_input", "authors")), "filter.gain_input")
        self.innovation = str(fcfg.pop("innovation", "product"))
        if self.innovation not in ("product", "linear"):
            raise ConfigurationError(f"filter.innovation must be product or linear, got {self.innovation!r}")
        state_dim = features.state_vector_dim(self.state_input)
        #: the GRU reads the mass matrix with the authors' gain input when the trunk does
        self.gain_reads_mass = self.gain_input == "authors" and bool(mcfg.feed_mass_matrix)
        if fcfg["name"] == "kalmannet":
            fdim = features.gain_input_dim(self.gain_input, state_dim)
            fdim += state.QD_DIM ** 2 if self.gain_reads_mass else 0
            fcfg.update(feature_dim=fdim, embedding_dim=int(mcfg.hidden), gru_size=int(mcfg.gru_size),
                        reads_mass_matrix=self.gain_reads_mass)
        self.filter = FILTERS.build(fcfg)
        if self.filter.fuses and not self.dynamics.simulates:
            raise ConfigurationError(
                f"filter={self.filter.name} fuses a physics prediction with the observation: it needs "
                "dynamics=pd or dynamics=pd_inertia_bias (got dynamics=none)")
        # learned bone lengths belong to the rows that train (the TRACE-like rows keep the Human3.6M average)
        trains = self.dynamics.simulates or self.filter.learned
        self.fk = ForwardKinematics(learn_bone_lengths=bool(mcfg.learn_bone_lengths) and trains)
        self.net = None
        if self.dynamics.simulates:
            rest = state.identity_q(1, dtype=torch.float64)
            rest_j = torch.as_tensor(contact_jacobians(self.dynamics.character, rest)[0, :, 1]).transpose(-1, -2)
            self.net = OSDNet(state_dim, hidden=int(mcfg.hidden), n_layers=int(mcfg.n_layers),
                              feed_mass_matrix=bool(mcfg.feed_mass_matrix),
                              inertia_bias=self.dynamics.inertia_bias,
                              inertia_bias_scale=float(mcfg.inertia_bias_scale),
                              # the authors' foot forces are accelerations (vertical bias 9.81), scaled by the
                              # mass in the dynamics; otherwise forces in newtons (bias 9.81 m_total)
                              total_mass=1.0 if self.dynamics.force_per_unit_mass else self.dynamics.total_mass,
                              rest_jacobian=rest_j)
            # complementary low-pass on the observed joint angles (authors: learnable alpha, init 0.9)
            alpha = mcfg.get("complementary_alpha", None)
            self.comp_alpha = None if alpha is None else nn.Parameter(
                torch.tensor(float(alpha)), requires_grad=bool(mcfg.get("complementary_learnable", True)))
            self.observation_noise = float(mcfg.get("observation_noise", 0.0))
            noise_mask = torch.ones(state.Q_DIM)
            noise_mask[state.ROOT_QUAT_W] = 0.0  # the authors leave the quaternion's w noise-free
            self.register_buffer("noise_mask", noise_mask, persistent=False)
        if self.filter.fuses:  # observation / adaptation matrices (trained, fixed at test)
            self.H = nn.Parameter(torch.eye(state.Q_DIM))
            self.C = nn.Parameter(torch.eye(state.Q_DIM))
        # `compile=true`: the closed-loop step through torch.compile (Pinocchio stays outside the graph)
        # (automatic dynamic shapes: a batch-size change recompiles once, then the batch dim is symbolic)
        self._compiled = bool(cfg.get("compile", False))
        self._step = torch.compile(self._step_eager) if self._compiled else self._step_eager

    @property
    def trainable(self) -> bool:
        return self.net is not None or self.filter.learned

    @property
    def online(self) -> bool:
        return self.filter.online

    @property
    def compiled(self) -> bool:
        """True when the step runs through torch.compile (``compile=true``). (A flag, not ``self._step is not
        self._step_eager``: every attribute access makes a new bound method, so that test is always true.)"""
        return self._compiled

    # ---------------------------------------------------------------------------------------
    def _feet(self, q: torch.Tensor) -> torch.Tensor:
        return self.fk(q, FOOT_POINTS)

    def init_loop(self, obs0: torch.Tensor) -> LoopState:
        """Start from the (pre-filtered) first observation (B, 67) at rest."""
        q0 = state.normalize_root_quat(obs0)
        qd0 = torch.zeros(*q0.shape[:-1], state.QD_DIM, dtype=q0.dtype, device=q0.device)
        gs = self.filter.init_gain_state(q0.shape[0], q0.device, q0.dtype) if self.filter.fuses else None
        t0 = torch.zeros((), dtype=torch.long, device=q0.device)
        zeros = q0.new_zeros(q0.shape[0], state.Q_DIM)
        # distinct tensors (not q0 three times): torch.compile guards on aliasing and would recompile
        return LoopState(q0, qd0, q0.clone(), q0.clone(), self._feet(q0), gs, t0, q0.clone(),
                         contacts=q0.new_zeros(q0.shape[0], features.N_CONTACTS), last_obs_diff=zeros,
                         last_innovation=zeros.clone())

    def step(self, ls: LoopState, obs_next: torch.Tensor, valid_next: torch.Tensor | None = None
             ) -> tuple[LoopState, dict]:
        """One frame of the closed loop; obs_next (B, 67) is the pre-filtered observation of frame t+1,
        valid_next (B,) 1 where it exists, 0 where it is missing (no Kalman update: the filtered state is
        the prediction). None = all observed.

        Returns the new loop state and a dict of (B, ...) outputs: q, q_pred (B, 67), qdd (B, 66),
        contact_logit (B, 2), k_diag (B, 67) or None.
        """
        if valid_next is None:
            valid_next = torch.ones(obs_next.shape[0], dtype=obs_next.dtype, device=obs_next.device)
        if self.compiled and not torch.is_grad_enabled():  # the graph reads the folded weights, never builds them
            symmetric_fold.refresh(self)
        # (Pinocchio stays inside the compiled function, as graph breaks: passing its outputs in as graph
        # inputs was ~0.03 ms a frame faster but corrupted the heap in compiled training, torch 2.13)
        return self._step(ls, obs_next, valid_next)

    def _reset(self, obs, q, q_pred, replacement, qd, observed):
        """Root-rotation failure of the observation: (observation, velocity) after the reset rule.

        ``reset_mode: authors``: the yaw (z) component of the axis-angle between the observation's and the
        current state's root rotation above ``rotation_reset`` -> the observation's rotation and joints
        become ``replacement``'s and qd is zeroed. ``ours``: the rotation angle to the prediction above the
        threshold -> the root rotation is replaced, the root spin zeroed.
        """
        dyn = self.dynamics
        # (the conjugate, not the inverse: quat_log is invariant to a positive scale of its argument)
        if dyn.reset_mode == "authors":  # |yaw component| of the rotation vector (NaN at no rotation: no reset)
            yaw = state.abs_rotation_vector_component(
                state.quat_mul(state.root_quat(obs), state.quat_conjugate(state.root_quat(q))), 2)
            reset = (yaw > dyn.rotation_reset)[:, None] & observed
            fixed = state.with_root_position(replacement, obs)  # replacement's rotation and joints, obs's position
            return torch.where(reset, fixed, obs), torch.where(reset, 0.0, qd)
        angle = state.quat_log(state.quat_mul(state.root_quat(obs),
                                              state.quat_conjugate(state.root_quat(q_pred)))).norm(dim=-1)
        reset = (angle > dyn.rotation_reset)[:, None] & observed
        obs = torch.where(reset, state.with_root_quat(obs, state.root_quat(replacement)), obs)
        qd = torch.where(reset, state.compose_qd(qd[:, state.QD_ROOT_LIN], torch.zeros_like(qd[:, :3]),
                                                 qd[:, state.QD_JOINTS]), qd)
        return obs, qd

    def _low_pass(self, prev, obs):
        """Complementary filter on the joint angles: (1 - a) prev + a obs; root position and rotation from obs."""
        if self.comp_alpha is None:
            return obs
        a = self.comp_alpha.clamp(0.0, 1.0).to(obs)
        return state.with_joint_angles(obs, (1 - a) * prev + a * obs)

    def _step_eager(self, ls: LoopState, obs_next: torch.Tensor, valid: torch.Tensor) -> tuple[LoopState, dict]:
        dyn = self.dynamics
        q, qd = ls.q, ls.qd
        q_pred = state.integrate(q, qd, self.dt, dyn.quat_mode)
        obs = state.align_quat_hemisphere(obs_next, q_pred)
        observed = valid[:, None] > 0.5
        authors_state = self.state_input == "authors"
        m = h = com = m_inv = None
        host = dyn.host_state(q, qd)  # before this step queues any kernel (see PDDynamics.step_priors)
        if authors_state or self.net.feed_mass_matrix:  # the state vector carries the centre of mass / M
            m, h, com, m_inv = dyn.step_priors(host)
        m_in = m if self.net.feed_mass_matrix else None
        keypoints = self.fk(q) if authors_state else None
        feet = keypoints[:, FOOT_POINTS] if authors_state else self._feet(q)
        feet_features = torch.cat([feet, (feet - ls.feet) / self.dt], -1).flatten(1)
        # the authors' state vector reads the observation and velocity as they arrive (before reset, low-pass)
        obs_raw, qd_raw = obs, qd
        out = {"q_pred": q_pred}
        k_diag = None
        obs_diff, innov_feat = ls.last_obs_diff, ls.last_innovation
        if self.filter.fuses:
            hq = torch.nn.functional.linear(q_pred, self.H.to(q_pred))  # H q_{t+1|t} (one op)
            obs, qd = self._reset(obs, q, q_pred, hq, qd, observed)
            obs_lp = self._low_pass(ls.obs_lp, obs)
            obs_c = torch.nn.functional.linear(obs_lp, self.C.to(obs))
            if self.training and self.observation_noise > 0:  # the authors' training noise (not on w)
                obs_c = obs_c + self.observation_noise * torch.randn_like(obs_c) * self.noise_mask.to(obs_c)
            obs_c = state.normalize_root_quat(obs_c)
            raw_diff = evolution = update = None
            if self.gain_input == "authors":  # the frame's five product differences in one batched call
                pairs = [(obs_c, q), (obs_c, hq), (q, ls.q_prev), (q, ls.q_prior)]
                obs_diff, innov_feat, evolution, update, *rest = features.product_differences(
                    *pairs, *([(obs_raw, q)] if authors_state else []))
                raw_diff = rest[0] if rest else None
            else:
                obs_diff, innov_feat = features.observation_differences("compact", obs_c, q, hq)
            x = (features.state_vector("authors", q, qd_raw, obs_raw, keypoints, ls.contacts, com, raw_diff)
                 if authors_state else features.state_vector("compact", q, qd, obs_c))
            net = self.net(x, feet_features, m_in)
            gain_in = features.gain_input(self.gain_input, x, q, qd, ls.q_prev, ls.q_prior, obs_diff, innov_feat,
                                          ls.last_obs_diff, ls.last_innovation, evolution, update)
            k, gain_state = self.filter.gain(gain_in, net["embedding"], ls.gain_state, ls.t,
                                             mass_matrix=m if self.gain_reads_mass else None)
            # a missing observation: no update, K (valid x) = (valid K) x with 67 products, not 67^2
            gate = valid[:, None].to(k)
            if self.innovation == "product":  # the authors' quaternion-product innovation and update
                innovation = innov_feat if self.gain_input == "authors" else state.product_difference(obs_c, hq)
                q_filt = state.product_update(q_pred, matvec(k, innovation * gate))
            else:
                innovation = obs_c - hq
                q_filt = state.normalize_root_quat(q_pred + matvec(k, innovation * gate))
            start, target = q_pred, q_filt
            k_diag = torch.diagonal(k, dim1=-2, dim2=-1) * gate
        else:
            if dyn.reset_mode == "authors":  # the authors reset in their PD-only loop too
                obs, qd = self._reset(obs, q, q_pred, q, qd, observed)
            obs_lp = self._low_pass(ls.obs_lp, obs)
            x = (features.state_vector("authors", q, qd_raw, obs_raw, keypoints, ls.contacts, com) if authors_state
                 else features.state_vector("compact", q, qd, obs_lp))
            net = self.net(x, feet_features, m_in)
            gain_state = None
            # the PD tracks the (low-passed) observation: the authors' half-steps start at q_t and their end
            # pose is the output; with fixed sub-step errors the output is the prediction q_{t+1|t}
            start, target = (q, obs_lp) if dyn.substep_error == "reevaluate" else (q_pred, obs_lp)
        if m is None:  # the network did not need M: Pinocchio runs while a GPU works through the step so far
            m, h, _, m_inv = dyn.step_priors(host)
        kp, kd = dyn.gains(net["raw_gains"])
        rho = torch.sigmoid(net["contact_logit"])
        if dyn.contact_jacobian == "pinocchio":
            jac = dyn.foot_jacobians(q)
        else:
            jac = net["jacobian"]
        lam = dyn.contact_force(jac, rho, net["force"])
        qd_new, qdd, q_end = dyn.velocity_update(start, target, qd, kp, kd, m, h, lam, net["m_bias"], self.dt,
                                                 end_pose=not self.filter.fuses, m_inv=m_inv)
        if self.filter.fuses:
            q_next = q_filt
        else:
            q_next = q_end if dyn.substep_error == "reevaluate" else q_pred
        new = LoopState(q=q_next, qd=qd_new, q_prev=q, q_prior=q_pred, feet=feet, gain_state=gain_state, t=ls.t + 1,
                        obs_lp=obs_lp, contacts=rho, last_obs_diff=obs_diff, last_innovation=innov_feat)
        out.update(q=q_next, qdd=qdd, contact_logit=net["contact_logit"], k_diag=k_diag)
        return new, out

    # ---------------------------------------------------------------------------------------
    def rollout(self, obs: torch.Tensor, valid: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Run a whole batch of windows. obs (B, T, 67), valid (B, T) (1 = observed; None = all) -> dict of
        (B, T, ...) tensors: q (output poses), and with dynamics q_pred, qdd (B, T, 66), contact_logit
        (B, T, 2), k_diag. Missing frames hold the last observed value in ``obs`` (the data schema's rule),
        which is what the rows without fusion output or track there."""
        obs = self.filter.preprocess(obs)
        if not self.dynamics.simulates:
            return {"q": obs}
        if valid is None:
            valid = torch.ones(obs.shape[:2], dtype=obs.dtype, device=obs.device)
        valid = valid.to(obs)
        ls = self.init_loop(obs[:, 0])
        q0 = ls.q[:, None]
        outs = []
        for t in range(obs.shape[1] - 1):
            ls, o = self.step(ls, obs[:, t + 1], valid[:, t + 1])
            outs.append(o)
        res = {}
        for key, first in outs[0].items():
            if first is None:
                continue
            seq = torch.stack([o[key] for o in outs], 1)
            head = q0 if key in ("q", "q_pred") else seq[:, :1]  # frame 0 has no step: repeat step 1's
            res[key] = torch.cat([head, seq], 1)
        return res


class OnlineTracker:
    """Frame-by-frame API: ``pose = tracker.step(observation)`` with the state carried between calls.

    observation: (67,) or (B, 67), a torch tensor or numpy array (converted to the system's dtype);
    returns the output pose of that frame, same shape. Offline filters (median, Gaussian) are refused:
    they need the whole sequence.

    Every frame is checked: a row with a NaN/inf value or a root quaternion far from unit length
    (|q| outside [0.5, 1.5], e.g. zero) is a **missing observation**: the last valid observation is held
    (a neutral pose at the origin before any), the Kalman update is skipped (the physics prediction goes
    on), and ``tracker.valid`` (B,) says which rows of the last frame were observed
    (``step(..., return_valid=True)`` returns it too). A bad frame is never propagated into the state.
    """

    QUAT_NORM_RANGE = (0.5, 1.5)

    def __init__(self, system: OSDSystem):
        if not system.online:
            raise ConfigurationError(f"filter={system.filter.name} is offline (whole-sequence smoothing); "
                                     "OnlineTracker needs an online filter")
        self.system = system.eval()
        self._dtype = next((p.dtype for p in system.parameters()), torch.float32)
        self.reset()

    def reset(self):
        """Forget the sequence: the next frame starts new sequences (any batch size)."""
        self.ls = None
        self._obs_state = None
        self._t = -1
        self._held: torch.Tensor | None = None
        self.valid: torch.Tensor | None = None

    def _checked(self, observation) -> tuple[torch.Tensor, torch.Tensor, bool]:
        """(B, 67) observation with bad rows replaced by the held one, (B,) validity, single-frame input."""
        try:
            obs = torch.as_tensor(observation)
        except (TypeError, ValueError, RuntimeError) as e:
            raise ValueError(f"observation: expected a (67,) or (B, 67) array of numbers ({e})") from None
        if not (obs.is_floating_point() or obs.dtype in (torch.int32, torch.int64)):
            raise ValueError(f"observation: expected numbers, got dtype {obs.dtype}")
        single = obs.dim() == 1
        obs = (obs[None] if single else obs).to(self._dtype)
        if obs.dim() != 2 or obs.shape[-1] != state.Q_DIM:
            raise ValueError(f"observation: expected shape ({state.Q_DIM},) or (B, {state.Q_DIM}) in the state layout "
                             f"of osdbench/core/state.py, got {tuple(torch.as_tensor(observation).shape)}")
        if self._held is not None and obs.shape[0] != self._held.shape[0]:
            raise ValueError(f"observation: batch size changed from {self._held.shape[0]} to {obs.shape[0]} "
                             "mid-sequence; call tracker.reset() to start new sequences")
        # |q|^2 against the squared range: a NaN or inf norm compares false (no nan_to_num needed)
        norm2 = state.root_quat(obs).square().sum(-1)
        lo, hi = self.QUAT_NORM_RANGE
        ok = torch.isfinite(obs).all(-1) & (norm2 > lo * lo) & (norm2 < hi * hi)
        held = self._held if self._held is not None else state.identity_q(obs.shape[0], dtype=obs.dtype)
        # valid rows (all finite) pass unchanged (online results must equal the offline rollout's); bad rows
        # are held: ``where`` takes nothing from the unselected row, NaN included
        obs = torch.where(ok[:, None], obs, held)
        self._held = obs
        return obs, ok, single

    def step(self, observation, return_valid: bool = False):
        # inference mode skips autograd's view and version bookkeeping (~0.25 ms a frame at batch 1); a
        # compiled step runs under no_grad instead (dynamo's guards reject inference tensors' key set)
        with torch.no_grad() if self.system.compiled else torch.inference_mode():
            return self._step(observation, return_valid)

    def _step(self, observation, return_valid: bool):
        obs, ok, single = self._checked(observation)
        self.valid = ok
        sysm, filt = self.system, self.system.filter
        self._t += 1
        if self._t == 0:
            self._obs_state = filt.init_observation_state(obs)
            y = obs
        else:
            y, self._obs_state = filt.step_observation(obs, self._obs_state, self._t)
        if not sysm.dynamics.simulates:
            pose = y
        elif self.ls is None:
            self.ls = sysm.init_loop(y)
            pose = self.ls.q
        else:
            self.ls, out = sysm.step(self.ls, y, ok.to(y))
            pose = out["q"]
        pose = pose[0] if single else pose
        if return_valid:
            return pose, (ok[0] if single else ok)
        return pose
