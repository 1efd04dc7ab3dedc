"""The authors' body frame and Euler axes, and the change of coordinates to ours.

The authors' proxy (``common/utils.py``'s ``forward_kinematics`` and ``common/smpl_human.urdf``) is built in a body
frame with x to the left, y up and z forward; ours (``osdbench.core.skeleton``) has x to the right, y forward and
z up. Both turn each joint by Euler angles ``Rz(a) Rx(b) Ry(c)`` about their own axes, so the same 60 numbers are
a different pose (their z is our y: their first angle turns about the forward axis, ours about the vertical)::

    v_ours = A v_theirs      R_joint,ours = A R_joint,theirs A^T      R_root,ours = R_root,theirs A^T

with A = :data:`AUTHORS_TO_OURS`.

:func:`to_authors` / :func:`from_authors` map a state between the two; :func:`velocity_map` is the Jacobian J with
``qd_ours = J qd_theirs`` at a pose (root linear velocity as is, a root-frame angular velocity by A, each joint's
Euler rates by the derivative of the change of Euler axes), so a mass matrix maps as ``J^T M_ours J`` and a
generalised force as ``J^T tau_ours``. Used by ``tools/authors_parity.py`` and ``tests/test_authors_frame.py``.
"""

from __future__ import annotations

import torch

from osdbench.core import state

#: their body frame -> ours: x left -> -x, y up -> z, z forward -> y (a rotation: det +1)
AUTHORS_TO_OURS = ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0))


def frame_rotation(like: torch.Tensor) -> torch.Tensor:
    """A = :data:`AUTHORS_TO_OURS` (3, 3) in ``like``'s dtype and device."""
    return torch.tensor(AUTHORS_TO_OURS, dtype=like.dtype, device=like.device)


def _joint_rotations(q: torch.Tensor) -> torch.Tensor:
    return state.euler_zxy_to_matrix(state.joint_angles(q).reshape(*q.shape[:-1], state.N_JOINTS, 3))


def _euler(rotations: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    return state.matrix_to_euler_zxy(rotations).reshape(*q.shape[:-1], 3 * state.N_JOINTS)


def to_authors(q: torch.Tensor) -> torch.Tensor:
    """Our q (..., 67) -> the same physical pose in their body frame and Euler axes (..., 67), in q's dtype."""
    a = frame_rotation(q)
    root = state.quat_to_matrix(state.root_quat(q)) @ a                       # world <- their body
    return state.compose_q(state.root_position(q), state.matrix_to_quat(root), _euler(a.T @ _joint_rotations(q) @ a, q))


def from_authors(q: torch.Tensor) -> torch.Tensor:
    """Their q (..., 67) -> ours (..., 67), in q's dtype: the inverse of :func:`to_authors`."""
    a = frame_rotation(q)
    root = state.quat_to_matrix(state.root_quat(q)) @ a.T
    return state.compose_q(state.root_position(q), state.matrix_to_quat(root), _euler(a @ _joint_rotations(q) @ a.T, q))


def velocity_map(q_authors: torch.Tensor) -> torch.Tensor:
    """J (B, 66, 66) with ``qd_ours = J qd_theirs`` at their poses q (B, 67), root angular velocities in the root
    frame (RBDL's floating base, ``dynamics.priors.root_angular_velocity: body``)."""
    q = q_authors.double()
    a = frame_rotation(q)
    b = q.shape[0]

    def ours(angles):  # (B, 20, 3) their Euler angles -> ours
        return state.matrix_to_euler_zxy(a @ state.euler_zxy_to_matrix(angles) @ a.T)

    angles = state.joint_angles(q).reshape(b, state.N_JOINTS, 3)
    # each joint's output depends on its own angles only: the batch Jacobian's diagonal blocks
    blocks = torch.func.vmap(torch.func.jacrev(lambda x: ours(x[None])[0]))(angles.reshape(-1, 3))
    blocks = blocks.reshape(b, state.N_JOINTS, 3, 3)
    jac = torch.zeros(b, state.QD_DIM, state.QD_DIM, dtype=q.dtype, device=q.device)
    jac[:, state.QD_ROOT_LIN, state.QD_ROOT_LIN] = torch.eye(3, dtype=q.dtype, device=q.device)
    jac[:, state.QD_ROOT_ANG, state.QD_ROOT_ANG] = a
    jac[:, state.QD_JOINTS, state.QD_JOINTS] = _block_diagonal(blocks)
    return jac


def _block_diagonal(blocks: torch.Tensor) -> torch.Tensor:
    """(B, n, 3, 3) -> (B, 3n, 3n) with the blocks on the diagonal."""
    b, n = blocks.shape[:2]
    out = blocks.new_zeros(b, n, 3, n, 3)
    idx = torch.arange(n, device=blocks.device)
    out[:, idx, :, idx, :] = blocks.permute(1, 0, 2, 3)
    return out.reshape(b, 3 * n, 3 * n)
