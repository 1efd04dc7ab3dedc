"""Batched inverse kinematics: measured keypoints -> the proxy's q (T, 67) and per-bone scales.

One Adam optimisation over all frames at once (torch): keypoint error + temporal smoothness of the joint
angles + a joint-limit penalty (+ a weak prior on the bone log-scales). Used by the CMU retargeting
(``cmu.py``), the real-protocol ground truth (``real.py``) and ``osdbench refine``.

Feet (:class:`FeetTerms`, real datasets). The proxy's foot and toe points have no target in most keypoint
sets (COCO-17 has ankles only), so their rotation is free and the fitted toes can pass under the floor or
hang in the air while the foot is planted. A second stage of the fit moves only the ankle and foot joints'
pitch (which moves nothing but the foot and toe points, so the fit of the measured joints is unchanged)
under the foot terms, which hold the feet to the floor at z = 0 (our world):

* **floor**: no foot point (ankle, foot, toe) below the floor, every frame;
* **stance**: on frames where a foot is planted (``stance``, found from the measured joints by
  :func:`stance_from_joints`), its foot and toe points at the sole height (0, or the measured one) — the
  lowest point on the floor and the foot flat;
* **slide**: a planted foot's foot and toe points do not move horizontally between two stance frames;
* **sole**: where the dataset measures foot points (Fit3D's two per foot, whose anatomical identity the
  dataset does not document), the lowest of the proxy's foot/toe points follows the lowest measured one
  in height, every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from osdbench.core import state
from osdbench.core.skeleton import CONTACT_KEYPOINTS, JOINT_LIMITS, JOINT_NAMES, Skeleton
from osdbench.simulators.kinematics import forward_kinematics

#: the two sole points of each foot (the foot and toe keypoints), left then right
SOLE_KEYPOINTS = tuple(foot[1:] for foot in CONTACT_KEYPOINTS)
#: the ankle keypoint of each foot, left then right
ANKLE_KEYPOINTS = tuple(foot[0] for foot in CONTACT_KEYPOINTS)


@dataclass(frozen=True)
class FeetTerms:
    """The foot terms of a fit (weights multiply squared metres, like the keypoint error)."""

    stance: np.ndarray              # (T, 2) bool, left then right: the foot is planted
    floor_weight: float
    stance_weight: float
    slide_weight: float
    sole_weight: float
    sole_height: np.ndarray | None  # (T, 2) measured lowest foot-point height per foot, or None

    @classmethod
    def from_config(cls, c, stance: np.ndarray, sole_height: np.ndarray | None) -> "FeetTerms":
        """``c``: the ``dataset.ik_feet`` section (floor, stance, slide, sole weights)."""
        return cls(np.asarray(stance, bool), float(c.floor), float(c.stance), float(c.slide), float(c.sole),
                   sole_height)


def stance_from_joints(ankles: np.ndarray, fps: float, height_margin: float, max_speed: float,
                       sole_height: np.ndarray | None = None) -> np.ndarray:
    """Planted feet (T, 2) from measured ankles (T, 2, 3) (metres, z up, floor at 0).

    A foot is planted where its lowest measured point (the ankle, or the measured foot points' lowest
    height ``sole_height`` (T, 2) where the dataset has them) is within ``height_margin`` of that point's
    5th-percentile height over the recording, and the ankle moves slower than ``max_speed`` (m/s) towards
    the previous or the next frame. Per-recording percentiles absorb how high each dataset's ankle marker sits."""
    height = ankles[..., 2] if sole_height is None else sole_height
    low = np.percentile(height, 5, axis=0)
    step = np.linalg.norm(np.diff(ankles, axis=0), axis=-1) * fps  # (T-1, 2)
    if len(step) == 0:
        return height <= low + height_margin
    # still towards either neighbour: the frame a foot lands on and the frame it leaves from are planted
    speed = np.minimum(np.concatenate([step[:1], step]), np.concatenate([step, step[-1:]]))
    return (height <= low + height_margin) & (speed < max_speed)


def feet_report(keypoints: np.ndarray, stance: np.ndarray) -> dict:
    """How the fitted feet (keypoints (T, 26, 3)) sit on the floor: the lowest foot point during stance
    (mean and 95th percentile of its distance to the floor, mm) and the deepest point below it (mm)."""
    feet = keypoints[:, [k for foot in CONTACT_KEYPOINTS for k in foot], 2].reshape(len(keypoints), 2, 3)
    lowest = feet.min(-1)  # (T, 2)
    st = lowest[stance] if stance.any() else np.zeros(1)
    return {"stance_floor_mm": round(1000 * float(np.abs(st).mean()), 1),
            "stance_floor_p95_mm": round(1000 * float(np.percentile(np.abs(st), 95)), 1),
            "below_floor_mm": round(1000 * float(max(0.0, -feet.min())), 1)}


def fit_clip(target: np.ndarray, ids: list[int], iters: int = 600, lr: float = 0.03,
             smooth: float = 1.0, limit: float = 10.0, feet: FeetTerms | None = None,
             log_scale: np.ndarray | None = None, start_q: np.ndarray | None = None,
             weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Batched IK: target keypoints (T, K, 3) for keypoint ids -> (q (T, 67), keypoints (T, 26, 3),
    bone log-scales (26,), mean keypoint residual in metres). ``feet``: the foot terms (module docstring);
    ``log_scale`` (26,): the bones, held fixed (None: fitted with the poses). ``start_q`` (T, 67): the poses
    to start from (None: the root at the target's, arms down); ``weights`` (T, K): each target's weight in
    the keypoint term (None: all 1)."""
    start = None if start_q is None else _start_of(np.asarray(start_q, dtype=np.float64))
    with torch.enable_grad():  # an optimisation: needs gradients whatever the caller disabled
        return _fit_clip(target, ids, iters, lr, smooth, limit, feet, log_scale, start, weights)


def _start_of(q: np.ndarray):
    """(root position, root rotation vector, joint angles) of poses q (T, 67): a fit's starting point."""
    qt = torch.from_numpy(q)
    return (state.root_position(qt).clone(), state.quat_log(state.quat_normalize(state.root_quat(qt))),
            qt[:, state.JOINT_ANGLES].clone())


def _roughness(angles: torch.Tensor) -> torch.Tensor:
    """Mean squared second difference over frames of angles (T, n) (0 for T <= 2)."""
    if len(angles) <= 2:
        return angles.new_zeros(())
    return (angles[2:] - 2 * angles[1:-1] + angles[:-2]).square().mean()


def _violation(angles: torch.Tensor, lo: torch.Tensor, hi: torch.Tensor) -> torch.Tensor:
    """Mean squared excess of angles (T, n) beyond their limits (n,)."""
    return (torch.relu(lo - angles) + torch.relu(angles - hi)).square().mean()


def _limits_tensor():
    lim = np.array([JOINT_LIMITS[n] for n in JOINT_NAMES])  # (20, 3, 2)
    return torch.from_numpy(lim[..., 0]).reshape(60), torch.from_numpy(lim[..., 1]).reshape(60)


def _initial_root(target: torch.Tensor, ids: list[int]) -> torch.Tensor:
    """Root rotation vectors (T, 3) from the hips (right axis) and the spine (up axis: the thorax, or the
    shoulders' midpoint for keypoint sets without one, e.g. COCO)."""
    k = {kp: i for i, kp in enumerate(ids)}
    right = target[:, k[6]] - target[:, k[1]]
    upper = target[:, k[12]] if 12 in k else 0.5 * (target[:, k[14]] + target[:, k[19]])
    up = upper - target[:, k[0]]
    x = right / right.norm(dim=-1, keepdim=True)
    z = up - (up * x).sum(-1, keepdim=True) * x
    z = z / z.norm(dim=-1, keepdim=True)
    y = torch.cross(z, x, dim=-1)
    return state.quat_log(state.matrix_to_quat(torch.stack([x, y, z], -1)))


#: the 6 foot points (each foot's ankle, foot and toe, left then right) in the order :func:`feet_loss` reads
FOOT_POINT_IDS = tuple(k for foot in CONTACT_KEYPOINTS for k in foot)


def feet_loss(points: torch.Tensor, feet: FeetTerms) -> torch.Tensor:
    """The foot terms (module docstring) for fitted foot points (T, 6, 3) in :data:`FOOT_POINT_IDS` order."""
    floor = torch.relu(-points[..., 2]).square().mean()
    sole = points.reshape(len(points), 2, 3, 3)[:, :, 1:]  # (T, foot, point, xyz): the foot and toe points
    stance = torch.from_numpy(feet.stance).to(points.dtype)  # (T, 2)
    ground = (torch.zeros_like(stance) if feet.sole_height is None
              else torch.from_numpy(feet.sole_height).to(points.dtype))
    n_st = stance.sum().clamp(min=1.0)
    on_floor = ((sole[..., 2] - ground[..., None]).square().sum(-1) * stance).sum() / n_st
    both = stance[1:] * stance[:-1]
    slide = ((sole[1:, ..., :2] - sole[:-1, ..., :2]).square().sum((-1, -2)) * both).sum() / both.sum().clamp(min=1.0)
    loss = feet.floor_weight * floor + feet.stance_weight * on_floor + feet.slide_weight * slide
    if feet.sole_height is not None:
        lowest = -torch.logsumexp(-sole[..., 2] / 0.005, dim=-1) * 0.005  # soft minimum over foot and toe (T, 2)
        loss = loss + feet.sole_weight * (lowest - ground).square().mean()
    return loss


#: the pitch (x, the character's right axis; Z-X-Y chains) of the ankle and foot joints, both sides: angles
#: that move only the foot and toe points. Their yaw and roll stay as the first stage left them (the foot
#: points where the shank does): nothing measured decides them.
FOOT_ANGLES = torch.tensor([3 * JOINT_NAMES.index(j) + 1 for j in ("l_ankle", "l_foot", "r_ankle", "r_foot")])


def _fit_feet(q: torch.Tensor, bones: torch.Tensor, feet: FeetTerms, iters: int, lr: float, smooth: float,
              limit: float) -> torch.Tensor:
    """The second stage: with everything else of the fit ``q`` (T, 67) fixed, the ankle and foot joints'
    pitch under the foot terms (+ their smoothness and limits). Those angles move no keypoint but the
    foot and toe points, so the fit of the measured joints is unchanged. Returns all joint angles (T, 60)."""
    angles = q[:, state.JOINT_ANGLES].clone()
    free = angles[:, FOOT_ANGLES].clone().requires_grad_()
    lo, hi = (b[FOOT_ANGLES] for b in _limits_tensor())
    opt = torch.optim.Adam([free], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, iters)
    root_pos, root_quat = state.root_position(q), state.root_quat(q)
    for _ in range(iters):
        opt.zero_grad()
        a = angles.index_copy(1, FOOT_ANGLES, free)
        points = forward_kinematics(state.compose_q(root_pos, root_quat, a), bones, keypoints=FOOT_POINT_IDS)
        loss = feet_loss(points, feet) + smooth * _roughness(free) + limit * _violation(free, lo, hi)
        loss.backward()
        opt.step()
        sched.step()
    return angles.index_copy(1, FOOT_ANGLES, free.detach())


def keypoints_of(q: np.ndarray, log_scale: np.ndarray) -> np.ndarray:
    """Keypoints (T, 26, 3) of the proxy at q (T, 67) with the per-bone log scales (26,) a fit returned."""
    base = torch.from_numpy(Skeleton().offsets)
    scale = torch.as_tensor(np.asarray(log_scale, dtype=np.float64)).reshape(26, 1).exp()
    with torch.no_grad():
        return forward_kinematics(torch.as_tensor(np.asarray(q, dtype=np.float64)), base * scale).numpy()


def _initial_guess(tgt: torch.Tensor, ids: list[int]):
    """(root position (T, 3), root rotation vector (T, 3), joint angles (T, 60)) to start a fit from: the root
    at the target's, turned by the hips and spine, every joint at zero but the shoulders (arms down)."""
    angles = torch.zeros(len(tgt), 60, dtype=tgt.dtype)
    arm = [JOINT_NAMES.index(f"{s}_shoulder") * 3 + 2 for s in "lr"]
    angles[:, arm[0]], angles[:, arm[1]] = -1.2, 1.2  # start with the arms down, not in a T-pose
    return tgt[:, ids.index(0)].clone(), _initial_root(tgt, ids), angles


def _fit_clip(target, ids, iters, lr, smooth, limit, feet, fixed_bones=None, start=None, weights=None):
    torch.manual_seed(0)
    tgt = torch.from_numpy(target)
    base = torch.from_numpy(Skeleton().offsets)
    root_pos, root_rv, angles = (x.clone().requires_grad_() for x in (start or _initial_guess(tgt, ids)))
    if fixed_bones is None:
        log_scale = torch.zeros(26, 1, dtype=torch.float64, requires_grad=True)
    else:
        log_scale = torch.as_tensor(np.asarray(fixed_bones, dtype=np.float64)).reshape(26, 1)
    lo, hi = _limits_tensor()
    opt = torch.optim.Adam([root_pos, root_rv, angles] + ([log_scale] if fixed_bones is None else []), lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, iters)
    w = None if weights is None else torch.from_numpy(np.asarray(weights, dtype=np.float64))
    for _ in range(iters):
        opt.zero_grad()
        q = state.compose_q(root_pos, state.quat_exp(root_rv), angles)
        kp = forward_kinematics(q, base * log_scale.exp())
        sq = (kp[:, ids] - tgt).square().sum(-1)
        err = sq.mean() if w is None else (w * sq).sum() / w.sum()
        loss = (err + smooth * _roughness(angles) + limit * _violation(angles, lo, hi)
                + 1e-3 * log_scale.square().mean())
        loss.backward()
        opt.step()
        sched.step()
    if feet is not None:
        angles = _fit_feet(state.compose_q(root_pos, state.quat_exp(root_rv), angles).detach(),
                           base * log_scale.detach().exp(), feet, iters, lr, smooth, limit)
    with torch.no_grad():
        q = state.compose_q(root_pos, state.quat_exp(root_rv), angles)
        kp = forward_kinematics(q, base * log_scale.exp())
        resid = float((kp[:, ids] - tgt).norm(dim=-1).mean())
    return q.numpy(), kp.numpy(), log_scale.detach().numpy()[:, 0], resid
