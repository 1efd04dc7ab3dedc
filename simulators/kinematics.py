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
    """The tree level by level, restricted to the ancestors of ``keypoints`` (all when None).

    Every parent of a depth-d keypoint has depth d - 1, so each level reads its parents from the previous
    level's tensors by one index. Returns (joints used, [(level keypoints, parent positions in the previous
    level (long), index into the used joints' rotations + identity (long))], output order (long): where each
    requested keypoint sits in the concatenation [root, level 1, level 2, ...]).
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
    levels, previous, flat = [], [0], [0]
    for d in range(1, max(depth) + 1):
        level = [k for k in sorted(needed) if depth[k] == d]
        if level:
            levels.append((level, torch.tensor([previous.index(KEYPOINT_PARENTS[k]) for k in level]),
                           torch.tensor([slot.get(KEYPOINT_JOINT[k], len(joints)) for k in level])))
            previous = level
            flat += level
    ids = range(N_KEYPOINTS) if keypoints is None else keypoints
    return joints, levels, torch.tensor([flat.index(k) for k in ids])


def forward_kinematics(q: torch.Tensor, offsets: torch.Tensor, return_rotations: bool = False,
                       keypoints: tuple[int, ...] | None = None):
    """Keypoint positions (..., 26, 3) for configurations q (..., 67) and bone offsets (26, 3) or (..., 26, 3).

    Processes the tree level by level (all keypoints of one depth in one batched op, their parents read
    from the previous level by one index). ``keypoints`` (a tuple of indices) restricts the work to their
    ancestors and returns (..., len(keypoints), 3). With ``return_rotations`` also returns the world
    rotation of each keypoint's frame (..., K, 3, 3).
    """
    joints, levels, order = _plan(None if keypoints is None else tuple(keypoints))
    batch = q.shape[:-1]
    dev = q.device
    offsets = offsets.to(q.dtype).expand(*batch, N_KEYPOINTS, 3)
    angles = state.joint_angles(q)
    if len(joints) < angles.shape[-2]:
        angles = angles[..., joints, :]
    local = state.euler_zxy_to_matrix(angles)  # (..., J, 3, 3) and the identity for joint-less keypoints
    local = torch.cat([local, torch.eye(3, dtype=q.dtype, device=dev).expand(*batch, 1, 3, 3)], -3)
    p = state.root_position(q)[..., None, :]                  # (..., 1, 3): level 0, the root
    r = state.quat_to_matrix(state.root_quat(q))[..., None, :, :]
    ps, rs = [p], [r]
    for level, parents, slots in levels:
        parents, slots = parents.to(dev), slots.to(dev)
        r_par = r.index_select(-3, parents)                   # (..., L, 3, 3)
        p = p.index_select(-2, parents) + (r_par @ offsets[..., level, :, None]).squeeze(-1)
        r = r_par @ local.index_select(-3, slots)
        ps.append(p)
        rs.append(r)
    order = order.to(dev)
    positions = torch.cat(ps, -2).index_select(-2, order)
    if return_rotations:
        return positions, torch.cat(rs, -3).index_select(-3, order)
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
