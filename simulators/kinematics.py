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
_EYE4 = torch.eye(4)


def _plan(keypoints: tuple[int, ...] | None, device: torch.device):
    """Memoised :func:`_make_plan`, its index tensors on ``device`` (a plain dict, which torch.compile
    traces without a warning)."""
    key = (keypoints, str(device))
    if key not in _PLANS:  # ordinary tensors even when first asked for in inference mode (autograd reuses them)
        with torch.inference_mode(False):
            _PLANS[key] = _placed_plan(keypoints, device)
    return _PLANS[key]


def _placed_plan(keypoints, device):
    joints, links, slots, level_sizes, parents, order = _make_plan(keypoints)
    return (joints, links.to(device), slots.to(device), level_sizes, [p.to(device) for p in parents],
            order.to(device))


def _make_plan(keypoints: tuple[int, ...] | None):
    """The tree level by level, restricted to the ancestors of ``keypoints`` (all when None).

    Every parent of a depth-d keypoint has depth d - 1, so each level reads its parents from the previous
    level by one index. Returns (joints used; the non-root keypoints in level order (long); for each of
    them the index into the used joints' rotations + identity (long); the level sizes; per level the
    parents' positions in the previous level (long); output order (long): where each requested keypoint
    sits in the concatenation [root, level 1, level 2, ...]).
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
    previous, flat, sizes, parents = [0], [0], [], []
    for d in range(1, max(depth) + 1):
        level = [k for k in sorted(needed) if depth[k] == d]
        if level:
            parents.append(torch.tensor([previous.index(KEYPOINT_PARENTS[k]) for k in level]))
            sizes.append(len(level))
            previous = level
            flat += level
    ids = range(N_KEYPOINTS) if keypoints is None else keypoints
    return (joints, torch.tensor(flat[1:]), torch.tensor([slot.get(KEYPOINT_JOINT[k], len(joints)) for k in flat[1:]]),
            sizes, parents, torch.tensor([flat.index(k) for k in ids]))


def forward_kinematics(q: torch.Tensor, offsets: torch.Tensor, return_rotations: bool = False,
                       keypoints: tuple[int, ...] | None = None):
    """Keypoint positions (..., 26, 3) for configurations q (..., 67) and bone offsets (26, 3) or (..., 26, 3).

    Each keypoint's frame is its parent's composed with a local transform [R_joint | offset] (identity
    rotation for joint-less keypoints). All local transforms are built at once (..., N, 3, 4) + the row
    [0, 0, 0, 1]; the tree is then processed level by level, one gather of the parents' (3, 4) frames and
    one batched product per level. ``keypoints`` (a tuple of indices) restricts the work to their ancestors
    and returns (..., len(keypoints), 3). With ``return_rotations`` also returns the world rotation of each
    keypoint's frame (..., K, 3, 3).
    """
    joints, links, slots, level_sizes, parents, order = _plan(
        None if keypoints is None else tuple(keypoints), q.device)
    batch = q.shape[:-1]
    angles = state.joint_angles(q)
    if len(joints) < angles.shape[-2]:
        angles = angles[..., joints, :]
    rot = state.euler_zxy_to_matrix(angles)  # (..., J, 3, 3) and the identity for joint-less keypoints
    eye = state.constant_like(_EYE4, q)
    rot = torch.cat([rot, eye[:3, :3].expand(*batch, 1, 3, 3)], -3).index_select(-3, slots)
    link = offsets.to(q.dtype).index_select(-2, links).unsqueeze(-1).expand(*batch, len(links), 3, 1)
    local = torch.cat([rot, link], -1)                                       # (..., N, 3, 4)
    bottom = eye[3:].expand(*batch, len(links), 1, 4)                        # [0 0 0 1]
    local = torch.cat([local, bottom], -2).split(level_sizes, -3)           # per level (..., L, 4, 4)
    frame = torch.cat([state.quat_to_matrix(state.root_quat(q)), state.root_position(q).unsqueeze(-1)],
                      -1).unsqueeze(-3)                                     # (..., 1, 3, 4): the root
    frames = [frame]
    for par, loc in zip(parents, local):
        frame = frame.index_select(-3, par) @ loc
        frames.append(frame)
    frames = torch.cat(frames, -3).index_select(-3, order)                 # (..., K, 3, 4)
    if return_rotations:
        return frames[..., 3], frames[..., :3]
    return frames[..., 3]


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
