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


def _depth_levels() -> list[list[int]]:
    depth = [0] * N_KEYPOINTS
    for k in range(1, N_KEYPOINTS):
        depth[k] = depth[KEYPOINT_PARENTS[k]] + 1
    return [[k for k in range(N_KEYPOINTS) if depth[k] == d] for d in range(1, max(depth) + 1)]


_LEVELS = _depth_levels()


def forward_kinematics(q: torch.Tensor, offsets: torch.Tensor, return_rotations: bool = False):
    """Keypoint positions (..., 26, 3) for configurations q (..., 67) and bone offsets (26, 3) or (..., 26, 3).

    Processes the tree level by level (all keypoints of one depth in one batched op). With
    ``return_rotations`` also returns the world rotation of each keypoint's frame (..., 26, 3, 3).
    """
    batch = q.shape[:-1]
    offsets = offsets.to(q.dtype).expand(*batch, N_KEYPOINTS, 3)
    local = state.euler_zxy_to_matrix(state.joint_angles(q))  # (..., 20, 3, 3)
    pos = [None] * N_KEYPOINTS
    rot = [None] * N_KEYPOINTS
    pos[0] = state.root_position(q)
    rot[0] = state.quat_to_matrix(state.root_quat(q))
    for level in _LEVELS:
        parents = [KEYPOINT_PARENTS[k] for k in level]
        r_par = torch.stack([rot[p] for p in parents], -3)  # (..., L, 3, 3)
        p_par = torch.stack([pos[p] for p in parents], -2)  # (..., L, 3)
        off = offsets[..., level, :]
        p_new = p_par + (r_par @ off.unsqueeze(-1)).squeeze(-1)
        joints = [KEYPOINT_JOINT[k] for k in level]
        has_joint = [j >= 0 for j in joints]
        if any(has_joint):
            loc = local[..., [max(j, 0) for j in joints], :, :]
            eye = torch.eye(3, dtype=q.dtype, device=q.device)
            mask = torch.tensor(has_joint, device=q.device)[:, None, None]
            r_new = r_par @ torch.where(mask, loc, eye)
        else:
            r_new = r_par
        for i, k in enumerate(level):
            pos[k] = p_new[..., i, :]
            rot[k] = r_new[..., i, :, :]
    positions = torch.stack(pos, -2)
    if return_rotations:
        return positions, torch.stack(rot, -3)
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

    def forward(self, q: torch.Tensor) -> torch.Tensor:
        return forward_kinematics(q, self.offsets.to(q.dtype))
