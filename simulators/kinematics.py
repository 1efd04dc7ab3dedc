"""Differentiable forward kinematics in torch for the 26 keypoints (matches Pinocchio's frames).

    >>> fk = ForwardKinematics()                      # Human3.6M-average bone offsets, fixed
    >>> p = fk(q)                                      # q (..., 67) -> keypoints (..., 26, 3), metres
    >>> fk = ForwardKinematics(learn_bone_lengths=True)  # per-bone log-scale parameters (paper: learnable)
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench import state

from .skeleton import KEYPOINT_JOINT, KEYPOINT_PARENTS, N_KEYPOINTS, Skeleton


_PLANS: dict = {}


def _plan(keypoints: tuple[int, ...] | None):
    """Memoised :func:`_make_plan` (a plain dict, which torch.compile traces without a warning)."""
    if keypoints not in _PLANS:
        _PLANS[keypoints] = _make_plan(keypoints)
    return _PLANS[keypoints]


def _make_plan(keypoints: tuple[int, ...] | None):
    """Levels of the tree restricted to the ancestors of ``keypoints`` (all when None).

    Returns (joints used, [(level keypoints, parents, index into the used joints' rotations + identity)]).
    """
    needed = set(range(N_KEYPOINTS)) if keypoints is None else set()
    for k in keypoints or ():
        while k >= 0:
            needed.add(k)
            k = KEYPOINT_PARENTS[k]
    depth = [0] * N_KEYPOINTS
    for k in range(1, N_KEYPOINTS):
        depth[k] = depth[KEYPOINT_PARENTS[k]] + 1
    joints = sorted({KEYPOINT_JOINT[k] for k in needed if KEYPOINT_JOINT[k] >= 0})
    slot = {j: i for i, j in enumerate(joints)}
    levels = []
    for d in range(1, max(depth) + 1):
        level = [k for k in sorted(needed) if depth[k] == d]
        if level:
            levels.append((level, [KEYPOINT_PARENTS[k] for k in level],
                           [slot.get(KEYPOINT_JOINT[k], len(joints)) for k in level]))
    return joints, levels


def forward_kinematics(q: torch.Tensor, offsets: torch.Tensor, return_rotations: bool = False,
                       keypoints: tuple[int, ...] | None = None):
    """Keypoint positions (..., 26, 3) for configurations q (..., 67) and bone offsets (26, 3) or (..., 26, 3).

    Processes the tree level by level (all keypoints of one depth in one batched op). ``keypoints``
    (a tuple of indices) restricts the work to their ancestors and returns (..., len(keypoints), 3).
    With ``return_rotations`` also returns the world rotation of each keypoint's frame (..., K, 3, 3).
    """
    joints, levels = _plan(None if keypoints is None else tuple(keypoints))
    batch = q.shape[:-1]
    offsets = offsets.to(q.dtype).expand(*batch, N_KEYPOINTS, 3)
    angles = state.joint_angles(q)
    if len(joints) < angles.shape[-2]:
        angles = angles[..., joints, :]
    local = state.euler_zxy_to_matrix(angles)  # (..., J, 3, 3) and the identity for joint-less keypoints
    local = torch.cat([local, torch.eye(3, dtype=q.dtype, device=q.device).expand(*batch, 1, 3, 3)], -3)
    pos = [None] * N_KEYPOINTS
    rot = [None] * N_KEYPOINTS
    pos[0] = state.root_position(q)
    rot[0] = state.quat_to_matrix(state.root_quat(q))
    for level, parents, slots in levels:
        r_par = torch.stack([rot[p] for p in parents], -3)  # (..., L, 3, 3)
        p_par = torch.stack([pos[p] for p in parents], -2)  # (..., L, 3)
        p_new = p_par + (r_par @ offsets[..., level, :, None]).squeeze(-1)
        r_new = r_par @ local[..., slots, :, :]
        for i, k in enumerate(level):
            pos[k] = p_new[..., i, :]
            rot[k] = r_new[..., i, :, :]
    ids = range(N_KEYPOINTS) if keypoints is None else keypoints
    positions = torch.stack([pos[k] for k in ids], -2)
    if return_rotations:
        return positions, torch.stack([rot[k] for k in ids], -3)
    return positions


class ForwardKinematics(nn.Module):
    """``nn.Module`` wrapper holding the bone offsets (optionally learnable per-bone scales)."""

    def __init__(self, skeleton: Skeleton | None = None, learn_bone_lengths: bool = False):
        super().__init__()
        skeleton = skeleton or Skeleton()
        self.register_buffer("base_offsets", torch.as_tensor(skeleton.offsets, dtype=torch.float32))
        self.log_scale = nn.Parameter(torch.zeros(N_KEYPOINTS, 1), requires_grad=learn_bone_lengths)

    @property
    def offsets(self) -> torch.Tensor:
        return self.base_offsets * self.log_scale.exp()

    def forward(self, q: torch.Tensor, keypoints: tuple[int, ...] | None = None) -> torch.Tensor:
        """q (..., 67) -> keypoints (..., 26, 3), or (..., len(keypoints), 3) for a subset."""
        return forward_kinematics(q, self.offsets.to(q.dtype), keypoints=keypoints)
