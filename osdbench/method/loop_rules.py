"""The closed loop's variants, each a small object chosen at construction from ``configs/model/osdnet.yaml``:
how a root-rotation failure of the observation is reset (``model.reset``), how the innovation is formed
and applied (``model.innovation``, paper eq. 3: the authors' quaternion product, the raw vector, or the
rotation group's geodesic form), what the loop does when observations return after a gap
(``model.after_gap``), and the state it starts from (``model.initial_state``, ``model.initial_velocity``).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from osdbench.core import state
from osdbench.simulators.force_laws import matvec


class AuthorsReset:
    """``rule: authors``: the yaw (z) component of the axis-angle between the observation's and the current
    state's root rotation above ``threshold`` -> the observation's rotation and joints become the
    replacement's (its position kept) and qd is zeroed. Applied in the tracking (PD-only) loop too."""

    name = "authors"
    in_tracking_loop = True

    def __init__(self, threshold: float):
        self.threshold = float(threshold)

    def __call__(self, obs, q, q_pred, replacement, qd, observed):
        """obs, q, q_pred, replacement (B, 67), qd (B, 66), observed (B, 1) -> (observation, velocity)."""
        # (the conjugate, not the inverse: quat_log is invariant to a positive scale of its argument)
        # |yaw component| of the rotation vector (NaN at no rotation: no reset)
        yaw = state.abs_rotation_vector_component(
            state.quat_mul(state.root_quat(obs), state.quat_conjugate(state.root_quat(q))), 2)
        reset = (yaw > self.threshold)[:, None] & observed
        fixed = state.with_root_position(replacement, obs)  # replacement's rotation and joints, obs's position
        return torch.where(reset, fixed, obs), torch.where(reset, 0.0, qd)


class OursReset(AuthorsReset):
    """``rule: ours``: the rotation angle to the prediction above ``threshold`` -> the root rotation is
    replaced by the replacement's, the root spin zeroed. Fusing rows only."""

    name = "ours"
    in_tracking_loop = False

    def __call__(self, obs, q, q_pred, replacement, qd, observed):
        angle = state.quat_log(state.quat_mul(state.root_quat(obs),
                                              state.quat_conjugate(state.root_quat(q_pred)))).norm(dim=-1)
        reset = (angle > self.threshold)[:, None] & observed
        obs = torch.where(reset, state.with_root_quat(obs, state.root_quat(replacement)), obs)
        qd = torch.where(reset, state.compose_qd(qd[:, state.QD_ROOT_LIN], torch.zeros_like(qd[:, :3]),
                                                 qd[:, state.QD_JOINTS]), qd)
        return obs, qd


RESET_RULES = {"authors": AuthorsReset, "ours": OursReset}


class ProductInnovation:
    """``innovation: product`` (the authors'): Delta = [Delta p, obs (x) (H q)^-1 (w >= 0), Delta theta], the
    root rotation updated as q + 1/2 (K Delta)_quat (x) q."""

    name = "product"

    def innovation(self, obs_c: torch.Tensor, hq: torch.Tensor, precomputed: torch.Tensor | None) -> torch.Tensor:
        """(B, 67) innovation of the conditioned observation against H q_{t+1|t}; ``precomputed``: the same
        difference when the gain input already formed it."""
        return precomputed if precomputed is not None else state.product_difference(obs_c, hq)

    def update(self, q_pred: torch.Tensor, k: torch.Tensor, innovation: torch.Tensor) -> torch.Tensor:
        """q_{t+1|t+1} (B, 67) from q_{t+1|t}, K (B, 67, 67) and the (gated) innovation (B, 67) (eq. 3)."""
        return state.product_update(q_pred, matvec(k, innovation))


class LinearInnovation:
    """``innovation: linear``: the raw 67-vector difference, the update renormalised."""

    name = "linear"

    def innovation(self, obs_c, hq, precomputed):
        return obs_c - hq

    def update(self, q_pred, k, innovation):
        return state.normalize_root_quat(q_pred + matvec(k, innovation))


class GeodesicInnovation:
    """``innovation: geodesic``: Delta = [Delta p, rotation vector of obs (x) (H q)^-1, 0, Delta theta], the
    root rotation turned by exp((K Delta)_xyz) -- the Kalman update on the rotation group (``x [+] K (y [-] x)``):
    K = k I moves every part, the root's rotation included, k of the way to the observation. The product form
    moves the rotation k a / (2 + k) and adds K's w column (which meets the innovation's w, about 1) every frame."""

    name = "geodesic"

    def innovation(self, obs_c, hq, precomputed):
        return state.geodesic_difference(obs_c, hq)  # (the gain input's product difference is not this one)

    def update(self, q_pred, k, innovation):
        return state.geodesic_update(q_pred, matvec(k, innovation))


INNOVATIONS = {"product": ProductInnovation, "linear": LinearInnovation, "geodesic": GeodesicInnovation}


def observed_after_gap(valid: torch.Tensor, unobserved: torch.Tensor) -> torch.Tensor:
    """(B, 1) True where frame t+1 is observed (``valid`` (B,) > 0.5) after one or more missing frames
    (``unobserved`` (B, 1): frames predicted since the last observation, before frame t+1)."""
    return (valid > 0.5)[:, None] & (unobserved > 0)


class ContinueAfterGap:
    """``after_gap: continue``: when an observation arrives after missing frames the loop goes on from the state
    it predicted through the gap (the authors' loop has no gaps)."""

    name = "continue"

    def __call__(self, ls, obs, valid, start):
        return ls


class RestartAfterGap:
    """``after_gap: restart``: where an observation arrives after one or more missing frames, the loop starts
    again from it as from a sequence's first frame (``start(obs)``: the observation at rest, the gain's state,
    step count and low-pass as new); elsewhere it goes on. A state predicted through a gap is worth less than
    the observation: a Kalman filter's covariance grows over predict-only steps, its gain towards I."""

    name = "restart"

    def __call__(self, ls, obs, valid, start):
        """ls: the loop state before frame t+1, obs (B, 67) its (pre-filtered) observation, valid (B,) 1 where
        it exists; start: obs -> the loop state a sequence starting at obs begins with."""
        back = observed_after_gap(valid, ls.unobserved)
        if not bool(back.any()):  # (outside the compiled step: the loop syncs with the host every frame anyway)
            return ls
        return ls.where(back, start(obs))


AFTER_GAP_RULES = {"continue": ContinueAfterGap, "restart": RestartAfterGap}


class LoopStart(nn.Module):
    """The state a sequence's loop starts from, from its first (pre-filtered) observations.

    ``initial_state``: ``observation`` (ours): q_0 = the first observation, its quaternion normalised |
    ``learned`` (the authors' ``main.py``): q_0 = normalise(W (q_hat_0 + [b, 0])), W (67, 67) starting at the
    identity, b (3) a learned root-position offset, both trained and fixed at test.
    ``initial_velocity``: ``zero`` (ours): at rest | ``observed``: the velocity that carries the first
    observation to the second in one frame, ``difference(q_hat_1, q_hat_0) / dt`` (``state.integrate`` inverts
    it) | ``learned`` (the authors'): A e + c, e the authors' pose error of q_hat_1 against q_hat_0
    (``state.product_error``), A (66, 66) and c (66) trained. Without a second observation (a one-frame
    sequence, a restart after a gap) e = 0: ``observed`` starts at rest, ``learned`` at c.
    The learned parameters start where the authors' ``common/networks.py`` starts them (W: the identity plus
    1e-6 noise, b and c: 1e-2 noise, A: dt times unit noise), drawn from torch's global generator.
    """

    def __init__(self, initial_state: str, initial_velocity: str, dt: float):
        super().__init__()
        self.initial_state, self.initial_velocity, self.dt = initial_state, initial_velocity, float(dt)
        if initial_state == "learned":
            self.offset = nn.Parameter(1e-2 * torch.randn(3))
            self.state_map = nn.Parameter(torch.eye(state.Q_DIM) + 1e-6 * torch.randn(state.Q_DIM))
        if initial_velocity == "learned":
            self.velocity_map = nn.Parameter(self.dt * torch.randn(state.QD_DIM, state.QD_DIM))
            self.velocity_bias = nn.Parameter(1e-2 * torch.randn(state.QD_DIM))

    @property
    def needs_second_frame(self) -> bool:
        """True when the starting velocity reads the second observation."""
        return self.initial_velocity != "zero"

    def pose(self, obs0: torch.Tensor) -> torch.Tensor:
        """q_0 (B, 67) from the first observation (B, 67)."""
        if self.initial_state == "observation":
            return state.normalize_root_quat(obs0)
        shifted = obs0 + F.pad(self.offset.to(obs0), (0, state.Q_DIM - 3))
        return state.normalize_root_quat(F.linear(shifted, self.state_map.to(obs0)))

    def velocity(self, q0: torch.Tensor, obs0: torch.Tensor, obs1: torch.Tensor | None) -> torch.Tensor:
        """qd_0 (B, 66) of a loop starting at q0 (B, 67) from observations obs0 and obs1 (B, 67; None: none)."""
        zero = q0.new_zeros(*q0.shape[:-1], state.QD_DIM)
        if self.initial_velocity == "zero":
            return zero
        if self.initial_velocity == "observed":
            return zero if obs1 is None else state.difference(obs1, obs0) / self.dt
        error = zero if obs1 is None else state.product_error(obs1, obs0)
        return F.linear(error, self.velocity_map.to(q0), self.velocity_bias.to(q0))


INITIAL_STATES = ("observation", "learned")
INITIAL_VELOCITIES = ("zero", "observed", "learned")
