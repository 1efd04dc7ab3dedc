"""Differentiable forward kinematics in torch for the 26 keypoints (matches Pinocchio's frames).

    >>> fk = ForwardKinematics()                      # Human3.6M-average bone offsets, fixed
    >>> p = fk(q)                                      # q (..., 67) -> keypoints (..., 26, 3), metres
    >>> fk = ForwardKinematics(learn_bone_lengths=True)  # per-bone log-scale parameters (paper: learnable)
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from osdbench.core import state
from osdbench.core.skeleton import KEYPOINT_JOINT, KEYPOINT_PARENTS, N_KEYPOINTS, Skeleton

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
    joints, rot_index, links, ancestors, order = _make_plan(keypoints)
    levels, level_order = _level_plan(keypoints)
    return (joints, rot_index.to(device), links.to(device), [a.to(device) for a in ancestors], order.to(device),
            [(n.to(device), p.to(device)) for n, p in levels], level_order.to(device))


def _level_plan(keypoints: tuple[int, ...] | None):
    """The level-by-level scheme of :func:`_compose_by_level` for :func:`_make_plan`'s nodes: per depth d >= 1
    (node positions at depth d, each one's parent as a position in depth d - 1's list), and where each
    requested keypoint sits in the depths' lists concatenated (the root, depth 0, first)."""
    nodes = sorted(_needed(keypoints))
    pos = {k: i for i, k in enumerate(nodes)}
    depth = {k: 0 if KEYPOINT_PARENTS[k] < 0 else None for k in nodes}
    for k in nodes:  # parents come before children in keypoint order
        if depth[k] is None:
            depth[k] = depth[KEYPOINT_PARENTS[k]] + 1
    by_depth = [[k for k in nodes if depth[k] == d] for d in range(max(depth.values()) + 1)]
    levels = [(torch.tensor([pos[k] for k in ks]), torch.tensor([by_depth[d - 1].index(KEYPOINT_PARENTS[k])
                                                                 for k in ks]))
              for d, ks in enumerate(by_depth) if d]
    flat = [k for ks in by_depth for k in ks]
    ids = range(N_KEYPOINTS) if keypoints is None else keypoints
    return levels, torch.tensor([flat.index(k) for k in ids])


def _needed(keypoints: tuple[int, ...] | None) -> set[int]:
    """The keypoints FK computes for ``keypoints`` (None: all): those and their ancestors."""
    needed = set(range(N_KEYPOINTS)) if keypoints is None else {0}
    for k in keypoints or ():
        while k >= 0:
            needed.add(k)
            k = KEYPOINT_PARENTS[k]
    return needed


def _make_plan(keypoints: tuple[int, ...] | None):
    """The nodes FK needs (``keypoints`` and their ancestors; all when None) and the index tensors of the
    pointer-doubling scheme in :func:`forward_kinematics`.

    Node positions: the needed keypoints in increasing order (the root, keypoint 0, first), then one
    identity node I. Returns (joints used, sorted; for each node the row of its rotation in
    [root rotation, the used joints' rotations, identity]; the non-root nodes' keypoint indices (their
    bone offsets), with N_KEYPOINTS for I (a zero offset); per doubling round the index of each node's
    ancestor 2^r levels up (I above the root, I's own is I); where each requested keypoint sits).
    """
    nodes = sorted(_needed(keypoints))
    pos = {k: i for i, k in enumerate(nodes)}
    identity = len(nodes)
    joints = sorted({KEYPOINT_JOINT[k] for k in nodes if KEYPOINT_JOINT[k] >= 0})
    slot = {j: i for i, j in enumerate(joints)}
    rot_index = [0] + [1 + slot[KEYPOINT_JOINT[k]] if KEYPOINT_JOINT[k] >= 0 else 1 + len(joints) for k in nodes[1:]]
    rot_index.append(1 + len(joints))
    anc = [pos[KEYPOINT_PARENTS[k]] if k else identity for k in nodes] + [identity]
    ancestors = []
    while any(a != identity for a in anc):
        ancestors.append(torch.tensor(anc))
        anc = [anc[a] for a in anc]
    ids = range(N_KEYPOINTS) if keypoints is None else keypoints
    return (joints, torch.tensor(rot_index), torch.tensor(nodes[1:] + [N_KEYPOINTS]), ancestors,
            torch.tensor([pos[k] for k in ids]))


def forward_kinematics(q: torch.Tensor, offsets: torch.Tensor, return_rotations: bool = False,
                       keypoints: tuple[int, ...] | None = None):
    """Keypoint positions (..., 26, 3) for configurations q (..., 67) and bone offsets (26, 3) or (..., 26, 3).

    Each keypoint's frame is its parent's composed with a local transform [R_joint | offset] (identity
    rotation for joint-less keypoints; the root's is [R_root | p_root]): :func:`keypoints_from_rotations`
    with the root quaternion's and the joints' Euler ZXY matrices. ``keypoints`` (a tuple of indices)
    restricts the work to their ancestors and returns (..., len(keypoints), 3). With ``return_rotations``
    also returns the world rotation of each keypoint's frame (..., K, 3, 3).
    """
    joints = _plan(None if keypoints is None else tuple(keypoints), q.device)[0]
    angles = state.joint_angles(q)
    if len(joints) < angles.shape[-2]:
        angles = angles[..., joints, :]
    return _compose(state.root_position(q), state.quat_to_matrix(state.root_quat(q)),
                    state.euler_zxy_to_matrix(angles), offsets, return_rotations, keypoints)


def keypoints_from_rotations(root: torch.Tensor, rotations: torch.Tensor, offsets: torch.Tensor,
                             keypoints: tuple[int, ...] | None = None) -> torch.Tensor:
    """Keypoints (..., 26, 3) from the root position (..., 3) and the 21 rotation matrices (..., 21, 3, 3)
    (the root's, then the 20 joints' in ``JOINT_NAMES`` order) -- forward kinematics without Euler angles
    (their gradient is singular at x = +-90 degrees)."""
    joints = _plan(None if keypoints is None else tuple(keypoints), root.device)[0]
    joint_rot = rotations[..., 1:, :, :]
    if len(joints) < joint_rot.shape[-3]:
        joint_rot = joint_rot[..., joints, :, :]
    return _compose(root, rotations[..., 0, :, :], joint_rot, offsets, False, keypoints)


#: from this many frames a call composes level by level (25 products of 3 x 4 transforms for the whole body)
#: rather than by pointer doubling (81 products of 4 x 4, but 3 batched rounds: fewer dispatched ops, which
#: is what counts for the loop's one frame of a batch); the loss's windows and the IK's clips are larger
LEVELWISE_MIN_FRAMES = 256


def _compose(root, root_rot, joint_rot, offsets, return_rotations, keypoints):
    """The keypoints from the root position (..., 3), its rotation (..., 3, 3) and the used joints' rotations
    (..., J, 3, 3). All local transforms are built at once as (..., N + 1, 3, 4) [R | t] (an identity node
    last), then composed: below :data:`LEVELWISE_MIN_FRAMES` frames by pointer doubling (in round r every
    node's frame is left-multiplied by that of its ancestor 2^r levels up, the identity above the root: the
    8-deep tree in 3 rounds of one gather and one batched product each), above it level by level."""
    plan = _plan(None if keypoints is None else tuple(keypoints), root.device)
    _, rot_index, links, ancestors, order, levels, level_order = plan
    batch = root.shape[:-1]
    eye = state.constant_like(_EYE4, root)
    rot = torch.cat([root_rot.unsqueeze(-3), joint_rot,
                     eye[:3, :3].expand(*batch, 1, 3, 3)], -3).index_select(-3, rot_index)  # (..., N + 1, 3, 3)
    bones = torch.cat([offsets.to(root.dtype), torch.zeros_like(offsets[..., :1, :])], -2).index_select(-2, links)
    trans = torch.cat([root.unsqueeze(-2), bones.expand(*batch, len(links), 3)], -2)
    affine = torch.cat([rot, trans.unsqueeze(-1)], -1)  # (..., N + 1, 3, 4)
    if batch.numel() >= LEVELWISE_MIN_FRAMES:
        frames = _compose_by_level(affine, levels).index_select(-3, level_order)
    else:
        local = torch.cat([affine, eye[3:].expand(*batch, len(rot_index), 1, 4)], -2)  # (..., N + 1, 4, 4)
        for anc in ancestors:
            local = local.index_select(-3, anc) @ local
        frames = local.index_select(-3, order)[..., :3, :]  # (..., K, 3, 4)
    if return_rotations:
        return frames[..., 3], frames[..., :3]
    return frames[..., 3]


def _compose_by_level(affine: torch.Tensor, levels) -> torch.Tensor:
    """World transforms (..., N, 3, 4) of the local ones ``affine`` (..., N + 1, 3, 4) (node 0 the root's,
    already world), one depth at a time: a node's is its parent's [R | t] times its own, R R' | R t' + t.
    Returned in depth order (the root, then depth 1's nodes, ...; ``_level_plan``'s ``level_order`` reads it)."""
    world = [affine[..., :1, :, :]]
    for nodes, parents in levels:
        parent = world[-1].index_select(-3, parents)
        own = affine.index_select(-3, nodes)
        world.append(parent[..., :3] @ own + F.pad(parent[..., 3:], (3, 0)))
    return torch.cat(world, -3)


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

    def forward(self, q: torch.Tensor, keypoints: tuple[int, ...] | None = None,
                subject: torch.Tensor | None = None, frame: torch.Tensor | None = None) -> torch.Tensor:
        """q (B, ..., 67) -> keypoints (B, ..., 26, 3), or (B, ..., len(keypoints), 3) for a subset.

        ``subject``: per-sequence bone log scales (B, 26) (the sequence's own skeleton, e.g. the retargeting's
        fit), added to the learned ones: sequence b's bones are ``base * exp(log_scale + subject[b])``.
        None = the same bones for every sequence. ``frame``: R (3, 3) taking our body frame's vectors into the
        one q is written in (``core.authors_frame``: A^T for the authors'); None = ours. The keypoints are world
        positions either way."""
        offsets = self.offsets_for(subject, q.dim()).to(q.dtype)
        if frame is not None:
            offsets = offsets @ frame.to(q.dtype).T
        return forward_kinematics(q, offsets, keypoints=keypoints)

    def from_rotations(self, root: torch.Tensor, rotations: torch.Tensor, subject: torch.Tensor | None = None
                       ) -> torch.Tensor:
        """Keypoints (B, ..., 26, 3) from root positions (B, ..., 3) and rotation matrices (B, ..., 21, 3, 3)
        (:func:`keypoints_from_rotations`), on the bones of :meth:`forward`."""
        return keypoints_from_rotations(root, rotations, self.offsets_for(subject, root.dim()).to(root.dtype))

    def offsets_for(self, subject: torch.Tensor | None, q_dims: int = 2) -> torch.Tensor:
        """Bone offsets (26, 3), or (B, 1 x (q_dims - 2), 26, 3) with per-sequence log scales ``subject``
        (B, 26), shaped to broadcast against q (B, ..., 67) of ``q_dims`` dimensions."""
        if subject is None:
            return self.offsets
        log_scale = self.log_scale[:, 0] + subject.to(self.log_scale.dtype)  # (B, 26)
        bones = self.base_offsets * log_scale.exp()[..., None]                 # (B, 26, 3)
        return bones.reshape(bones.shape[0], *([1] * (q_dims - 2)), *bones.shape[1:])
