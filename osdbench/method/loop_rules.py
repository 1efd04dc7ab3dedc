"""The closed loop's variants, each a small object chosen at construction from ``configs/model/osdnet.yaml``:
how a root-rotation failure of the observation is reset (``model.reset``), how the innovation is formed
and applied (``model.innovation``, paper eq. 3: the authors' quaternion product, the raw vector, or the
rotation group's geodesic form), and what the loop does when observations return after a gap
(``model.after_gap``).
"""

from __future__ import annotations

import torch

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
        back = (valid > 0.5)[:, None] & (ls.unobserved > 0)  # (B, 1): observed again after a gap
        if not bool(back.any()):  # (outside the compiled step: the loop syncs with the host every frame anyway)
            return ls
        return ls.where(back, start(obs))


AFTER_GAP_RULES = {"continue": ContinueAfterGap, "restart": RestartAfterGap}
