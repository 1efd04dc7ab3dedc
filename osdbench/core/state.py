"""The state layout: the one module that indexes raw state vectors.

Layout (paper / authors' code, RBDL convention)::

    q  in R^67 = [root xyz (3) | root quaternion x,y,z (3) | 20 joints x 3 Euler ZXY (60) | root quat w (1)]
    qd in R^66 = [root linear velocity (3) | root angular velocity (3) | joint angle rates (60)]

Conventions (chosen here, tested in ``tests/test_state.py`` and ``tests/test_rigid_body.py``):

* world frame is z up, metres, radians;
* the root quaternion is (x, y, z, w), real part last, and rotates root-frame vectors into the world;
* root linear and angular velocity in ``qd`` are expressed in the **world** frame, so that
  ``q_{t+1} = q_t + qd_t dt`` holds for the position and ``quat_{t+1} = quat_t + 0.5 (omega * quat_t) dt``
  for the rotation (paper appendix E);
* each joint is a chain of revolute joints Z, X, Y: ``R_joint = Rz(a) @ Rx(b) @ Ry(c)`` for angles (a, b, c).

Pinocchio uses ``q = [xyz, quat xyzw, joints]`` and a LOCAL-frame root velocity; the conversion lives here
too (``to_pinocchio_q`` and friends) so that no other module does index arithmetic on raw vectors.
All torch functions accept arbitrary leading dimensions ``(...)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

N_JOINTS = 20  # ball joints of the proxy character
Q_DIM = 67
QD_DIM = 66

# --- q (67) -------------------------------------------------------------------------------
ROOT_POS = slice(0, 3)
ROOT_HEIGHT = 2  # the root's z (world z is up)
ROOT_QUAT_XYZ = slice(3, 6)
JOINT_ANGLES = slice(6, 66)
ROOT_QUAT_W = slice(66, 67)

# --- qd (66) and every tangent-space quantity (torques, forces, accelerations) ------------
QD_ROOT_LIN = slice(0, 3)
QD_ROOT_ANG = slice(3, 6)
QD_JOINTS = slice(6, 66)
QD_ROOT = slice(0, 6)  # the six unactuated root coordinates (linear, angular)

#: where the root quaternion (x, y, z, w) sits in q: one ``index_select`` instead of two slices and a cat
#: (the loop reads it ~20 times a frame; at batch 1 every dispatched op costs microseconds)
_ROOT_QUAT_INDEX = torch.tensor([3, 4, 5, 66])


def constant_like(t: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """A constant tensor on ``like``'s device (and, when floating, in its dtype): ``t`` itself when it already
    matches, otherwise converted once and cached (no per-call copy). The cache holds the source tensor too,
    so an id reused after the source is freed cannot return a stale conversion."""
    dtype = like.dtype if t.is_floating_point() else t.dtype
    if t.device == like.device and t.dtype == dtype:
        return t
    key = (id(t), like.device, dtype)
    hit = _CONVERTED.get(key)
    if hit is None or hit[0] is not t:
        with torch.inference_mode(False):  # an ordinary tensor: a cached inference tensor breaks autograd later
            hit = _CONVERTED[key] = (t, t.to(device=like.device, dtype=dtype))
    return hit[1]


_CONVERTED: dict = {}


def tangent_group_index(device=None) -> torch.Tensor:
    """(66,) long tensor: 0 for root translation, 1 for root rotation, 2 for joint coordinates."""
    idx = torch.full((QD_DIM,), 2, dtype=torch.long, device=device)
    idx[QD_ROOT_LIN] = 0
    idx[QD_ROOT_ANG] = 1
    return idx


# =========================================================================================
# split / join
# =========================================================================================
def root_position(q: torch.Tensor) -> torch.Tensor:
    """(..., 67) -> (..., 3) root translation."""
    return q[..., ROOT_POS]


def root_quat(q: torch.Tensor) -> torch.Tensor:
    """(..., 67) -> (..., 4) root quaternion (x, y, z, w)."""
    return q.index_select(-1, constant_like(_ROOT_QUAT_INDEX, q))


def joint_angles(q: torch.Tensor) -> torch.Tensor:
    """(..., 67) -> (..., 20, 3) Euler ZXY angles per joint."""
    return q[..., JOINT_ANGLES].reshape(*q.shape[:-1], N_JOINTS, 3)


#: q from [position (3) | quaternion x, y, z, w (4) | joint angles (60)]: w moves from slot 6 to the end
_COMPOSE_Q_INDEX = torch.tensor([0, 1, 2, 3, 4, 5, *range(7, 67), 6])


def compose_q(pos: torch.Tensor, quat: torch.Tensor, angles: torch.Tensor) -> torch.Tensor:
    """Build q (..., 67) from root position (..., 3), quaternion xyzw (..., 4), joint angles (..., 20, 3) or
    (..., 60). (One cat and one constant permutation.)"""
    angles = angles.reshape(*angles.shape[:-2], N_JOINTS * 3) if angles.shape[-1] == 3 else angles
    return torch.cat([pos, quat, angles], dim=-1).index_select(-1, constant_like(_COMPOSE_Q_INDEX, pos))


def with_root_quat(q: torch.Tensor, quat: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its root quaternion replaced by ``quat`` (..., 4) (one ``index_copy``)."""
    if quat.shape[:-1] != q.shape[:-1] or quat.dtype != q.dtype:
        return compose_q(root_position(q), quat, q[..., JOINT_ANGLES])
    return q.index_copy(-1, constant_like(_ROOT_QUAT_INDEX, q), quat)


_ROOT_POSITION_MASK = torch.zeros(Q_DIM, dtype=torch.bool)
_ROOT_POSITION_MASK[ROOT_POS] = True


def with_root_position(q: torch.Tensor, source: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its root position taken from ``source`` (..., 67) (one ``where``)."""
    return torch.where(constant_like(_ROOT_POSITION_MASK, q), source, q)


_ROOT_HORIZONTAL_ONE_HOT = torch.zeros(Q_DIM)
_ROOT_HORIZONTAL_ONE_HOT[ROOT_POS.start:ROOT_HEIGHT] = 1.0


def scale_root_horizontal(q: torch.Tensor, factor: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its root's horizontal position (x, y) multiplied by ``factor`` (..., broadcast against
    q's leading dims) about the origin; its height and everything else unchanged."""
    return q + (factor.unsqueeze(-1) - 1.0) * q * constant_like(_ROOT_HORIZONTAL_ONE_HOT, q)


_ROOT_HEIGHT_ONE_HOT = torch.zeros(Q_DIM)
_ROOT_HEIGHT_ONE_HOT[ROOT_HEIGHT] = 1.0


def shift_root_height(q: torch.Tensor, dz: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its root's z moved by ``dz`` (...) (the body raised for dz > 0)."""
    return q + dz.unsqueeze(-1) * constant_like(_ROOT_HEIGHT_ONE_HOT, q)


_JOINT_ANGLE_MASK = torch.zeros(Q_DIM, dtype=torch.bool)
_JOINT_ANGLE_MASK[JOINT_ANGLES] = True


def with_joint_angles(q: torch.Tensor, source: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its joint angles taken from ``source`` (..., 67) (one ``where``)."""
    return torch.where(constant_like(_JOINT_ANGLE_MASK, q), source, q)


def normalize_root_quat(q: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with a unit root quaternion."""
    return with_root_quat(q, quat_normalize(root_quat(q)))


def with_root_velocity_only(qd: torch.Tensor) -> torch.Tensor:
    """(..., 66) -> the same tangent vector with its 60 joint entries zeroed (the root's six kept)."""
    return torch.cat([qd[..., QD_ROOT], torch.zeros_like(qd[..., QD_JOINTS])], -1)


def compose_qd(lin: torch.Tensor, ang: torch.Tensor, joints: torch.Tensor) -> torch.Tensor:
    """(..., 3), (..., 3), (..., 60) -> (..., 66)."""
    return torch.cat([lin, ang, joints], dim=-1)


def identity_q(*batch: int, dtype=torch.float64, device=None) -> torch.Tensor:
    """The rest configuration (..., 67): root at the origin, identity rotation, all joint angles zero."""
    q = torch.zeros(*batch, Q_DIM, dtype=dtype, device=device)
    q[..., ROOT_QUAT_W] = 1.0
    return q


# =========================================================================================
# quaternions (x, y, z, w), real part last
# =========================================================================================
#: a * b = L(a) b with the left-multiplication matrix L(a) (4, 4) of a = (x, y, z, w), gathered from
#: [a, -a] (indices 0-3 = x, y, z, w; 4-7 = their negatives) row by row
_QUAT_LEFT_INDEX = torch.tensor([3, 6, 1, 0,    # x:  w bx - z by + y bz + x bw
                                 2, 3, 4, 1,    # y:  z bx + w by - x bz + y bw
                                 5, 0, 3, 2,    # z: -y bx + x by + w bz + z bw
                                 4, 5, 6, 3])   # w: -x bx - y by - z bz + w bw


def quat_mul(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b of (..., 4) quaternions (x, y, z, w), leading dims broadcast.

    As the matrix-vector product ``L(a) b`` with L(a) gathered from [a, -a] by one index (seven dispatched
    ops instead of fourteen: the loop calls this eight times per frame)::

        v = a_w b_v + b_w a_v + a_v x b_v,   w = a_w b_w - a_v . b_v
    """
    left = torch.cat([a, -a], -1).index_select(-1, constant_like(_QUAT_LEFT_INDEX, a))
    return (left.unflatten(-1, (4, 4)) * b.unsqueeze(-2)).sum(-1)


_CONJUGATE_SIGNS = torch.tensor([-1.0, -1.0, -1.0, 1.0])


def quat_conjugate(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) conjugate; equals the inverse for unit quaternions."""
    return q * constant_like(_CONJUGATE_SIGNS, q)


def quat_inverse(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) multiplicative inverse q^-1 = conj(q) / |q|^2."""
    return quat_conjugate(q) / (q * q).sum(-1, keepdim=True)


def quat_normalize(q: torch.Tensor, eps: float = 1e-12) -> torch.Tensor:
    """(..., 4) unit quaternion."""
    return q / q.norm(dim=-1, keepdim=True).clamp_min(eps)


def quat_exp(rotvec: torch.Tensor) -> torch.Tensor:
    """Rotation vector (..., 3) (axis * angle, radians) -> unit quaternion (..., 4). Smooth at 0."""
    angle = rotvec.norm(dim=-1, keepdim=True)
    half = 0.5 * angle
    # sin(x/2)/x with its Taylor series near zero so gradients stay finite
    small = angle < 1e-6
    safe = torch.where(small, torch.ones_like(angle), angle)
    k = torch.where(small, 0.5 - angle * angle / 48.0, torch.sin(half) / safe)
    return torch.cat([rotvec * k, torch.cos(half)], dim=-1)


def quat_log(q: torch.Tensor) -> torch.Tensor:
    """Unit quaternion (..., 4) -> rotation vector (..., 3) with angle in [0, pi] (shortest rotation).

    q and -q are the same rotation: with s = |v| and the sign of w folded into the factor,
    ``log q = sign(w) 2 atan2(s, |w|) / s * v`` (``2 / |w| * v`` below s = 1e-8, so the gradient at the
    identity is the exact 2 I). Invariant to a positive scale of q.
    """
    v, w = q[..., :3], q[..., 3:]
    twice_sign = torch.where(w < 0, -2.0, 2.0)
    aw = w.abs()
    s = v.norm(dim=-1, keepdim=True)
    small = s < 1e-8
    k = torch.where(small, aw.clamp_min(1e-12).reciprocal(), torch.atan2(s, aw) / torch.where(small, 1.0, s))
    return v * (twice_sign * k)


def abs_rotation_vector_component(q: torch.Tensor, axis: int) -> torch.Tensor:
    """``|quat_log(q)[..., axis]|`` (...,) for quaternions (..., 4) of any positive scale, in fewer ops:
    ``2 atan2(s, |w|) |v_axis| / s`` with s = |v|. At s = 0 (no rotation) the quotient is NaN, where the
    true value is 0: compare it (``> threshold`` is false for both), do not use it as a number."""
    v = q[..., :3]
    s = v.norm(dim=-1)
    return 2.0 * torch.atan2(s, q[..., 3].abs()) * v[..., axis].abs() / s


def quat_rotate(q: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
    """Rotate vectors v (..., 3) by unit quaternions q (..., 4)."""
    u = q[..., :3]
    w = q[..., 3:4]
    t = 2.0 * torch.cross(u, v, dim=-1)
    return v + w * t + torch.cross(u, t, dim=-1)


def _quat_matrix_map() -> torch.Tensor:
    """(16, 9): vec(R) = vec(u u^T) @ A for a unit quaternion u = (x, y, z, w); every entry of R is linear in
    the products u_i u_j (the diagonal uses 1 = x^2 + y^2 + z^2 + w^2)."""
    x, y, z, w = range(4)
    entries = [  # (row, col) of R -> [(coefficient, i, j)] with R[row, col] = sum c u_i u_j
        [(1, w, w), (1, x, x), (-1, y, y), (-1, z, z)], [(2, x, y), (-2, z, w)], [(2, x, z), (2, y, w)],
        [(2, x, y), (2, z, w)], [(1, w, w), (-1, x, x), (1, y, y), (-1, z, z)], [(2, y, z), (-2, x, w)],
        [(2, x, z), (-2, y, w)], [(2, y, z), (2, x, w)], [(1, w, w), (-1, x, x), (-1, y, y), (1, z, z)],
    ]
    a = torch.zeros(16, 9)
    for col, terms in enumerate(entries):
        for c, i, j in terms:
            a[4 * i + j, col] += c
    return a


_QUAT_MATRIX_MAP = _quat_matrix_map()


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """Quaternion (..., 4) xyzw (normalised here) -> rotation matrix (..., 3, 3).

    One outer product and one constant (16, 9) map (:func:`_quat_matrix_map`) instead of thirty scalar ops::

        R = (w^2 - v.v) I + 2 v v^T + 2 w [v]x
    """
    u = quat_normalize(q)
    outer = (u.unsqueeze(-1) * u.unsqueeze(-2)).flatten(-2)
    return (outer @ constant_like(_QUAT_MATRIX_MAP, u)).unflatten(-1, (3, 3))


def matrix_to_quat(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> unit quaternion (..., 4) xyzw with w >= 0 (Shepperd's method)."""
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    tr = m00 + m11 + m22
    cands = torch.stack(
        [
            torch.stack([m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                         m[..., 1, 0] - m[..., 0, 1], 1 + tr], -1),
            torch.stack([1 + m00 - m11 - m22, m[..., 0, 1] + m[..., 1, 0],
                         m[..., 0, 2] + m[..., 2, 0], m[..., 2, 1] - m[..., 1, 2]], -1),
            torch.stack([m[..., 0, 1] + m[..., 1, 0], 1 - m00 + m11 - m22,
                         m[..., 1, 2] + m[..., 2, 1], m[..., 0, 2] - m[..., 2, 0]], -1),
            torch.stack([m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                         1 - m00 - m11 + m22, m[..., 1, 0] - m[..., 0, 1]], -1),
        ],
        dim=-2,
    )  # (..., 4 candidates, 4)
    best = torch.stack([tr, m00, m11, m22], -1).argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4)).squeeze(-2)
    q = quat_normalize(q)
    return torch.where(q[..., 3:4] < 0, -q, q)


# =========================================================================================
# Euler ZXY (each joint: revolute Z, then X, then Y, intrinsic)
# =========================================================================================
#: the three elementary rotations Rz(a), Rx(b), Ry(c) (3 x 3 each, row-major) gathered from
#: [cos (a, b, c) | sin (a, b, c) | -sin (a, b, c) | 0 | 1] (indices 0-2, 3-5, 6-8, 9, 10)
_EULER_ZXY_INDEX = torch.tensor([0, 6, 9, 3, 0, 9, 9, 9, 10,    # Rz(a) = [[ca, -sa, 0], [sa, ca, 0], [0, 0, 1]]
                                 10, 9, 9, 9, 1, 7, 9, 4, 1,    # Rx(b) = [[1, 0, 0], [0, cb, -sb], [0, sb, cb]]
                                 2, 9, 5, 9, 10, 9, 8, 9, 2])   # Ry(c) = [[cc, 0, sc], [0, 1, 0], [-sc, 0, cc]]
_ZERO_ONE = torch.tensor([0.0, 1.0])
#: from this many rotations at once :func:`euler_zxy_to_matrix` writes the product out elementwise (5 x faster
#: forward and backward at the loss's 32 x 50 x 20 and the IK's clips); below it, the loop's one frame of a
#: batch (32 x 20), two batched 3 x 3 products (the form the loop's rollouts are pinned to)
EULER_ELEMENTWISE_MIN = 4096


def euler_zxy_to_matrix(angles: torch.Tensor) -> torch.Tensor:
    """Euler angles (..., 3) = (a, b, c) about (z, x, y) -> R = Rz(a) @ Rx(b) @ Ry(c), (..., 3, 3)::

        R = [[ca cc - sa sb sc, -sa cb, ca sc + sa sb cc],
             [sa cc + ca sb sc,  ca cb, sa sc - ca sb cc],
             [-cb sc,            sb,    cb cc           ]]

    Large batches (:data:`EULER_ELEMENTWISE_MIN`) compute the nine entries elementwise; small ones gather the
    three factors from one [cos, sin, -sin, 0, 1] tensor by a constant index and multiply them in two
    batched 3 x 3 products (a dozen dispatched ops). The two agree to rounding.
    """
    if angles.numel() >= 3 * EULER_ELEMENTWISE_MIN:
        ca, cb, cc = torch.cos(angles).unbind(-1)
        sa, sb, sc = torch.sin(angles).unbind(-1)
        r = torch.stack([ca * cc - sa * sb * sc, -sa * cb, ca * sc + sa * sb * cc,
                         sa * cc + ca * sb * sc, ca * cb, sa * sc - ca * sb * cc,
                         -cb * sc, sb, cb * cc], -1)
        return r.unflatten(-1, (3, 3))
    c, s = torch.cos(angles), torch.sin(angles)
    table = torch.cat([c, s, -s, constant_like(_ZERO_ONE, c).expand(*c.shape[:-1], 2)], -1)
    factors = table.index_select(-1, constant_like(_EULER_ZXY_INDEX, c)).view(-1, 3, 3, 3)
    r = torch.bmm(torch.bmm(factors[:, 0], factors[:, 1]), factors[:, 2])
    return r.view(*angles.shape[:-1], 3, 3)


def matrix_to_euler_zxy(m: torch.Tensor) -> torch.Tensor:
    """Rotation matrix (..., 3, 3) -> Euler (z, x, y) with x in [-pi/2, pi/2]; inverse of euler_zxy_to_matrix.

    For R = Rz(a) Rx(b) Ry(c): R[2,1] = sin b, R[0,1] = -sin a cos b, R[1,1] = cos a cos b,
    R[2,0] = -cos b sin c, R[2,2] = cos b cos c.
    """
    b = torch.asin(m[..., 2, 1].clamp(-1.0, 1.0))
    a = torch.atan2(-m[..., 0, 1], m[..., 1, 1])
    c = torch.atan2(-m[..., 2, 0], m[..., 2, 2])
    return torch.stack([a, b, c], -1)


# =========================================================================================
# integration and differences on the configuration manifold
# =========================================================================================
#: [qd (66) | 0] -> the q layout (67): root velocity and joint rates at their slots, 0 at the quaternion's
_QD_TO_Q_INDEX = torch.tensor([0, 1, 2, 66, 66, 66, *range(6, 66), 66])
#: [qd (66) | 0] -> the angular velocity as a pure quaternion (wx, wy, wz, 0)
_OMEGA_QUAT_INDEX = torch.tensor([3, 4, 5, 66])


def integrate(q: torch.Tensor, qd: torch.Tensor, dt: float, quat_mode: str = "exp") -> torch.Tensor:
    """q (..., 67) advanced by velocity qd (..., 66) over dt.

    ``quat_mode="exp"``: exact rotation ``exp(omega dt) * quat``; ``"linear"``: the paper's first-order
    ``quat + 0.5 (omega * quat) dt`` followed by normalisation (appendix E). Position and joint angles
    advance in one product with qd scattered into the q layout.
    """
    qd = torch.broadcast_to(qd, (*q.shape[:-1], QD_DIM))
    padded = torch.nn.functional.pad(qd, (0, 1))
    moved = q + padded.index_select(-1, constant_like(_QD_TO_Q_INDEX, qd)) * dt
    quat = root_quat(q)
    if quat_mode == "exp":
        new_quat = quat_mul(quat_exp(qd[..., QD_ROOT_ANG] * dt), quat)
    elif quat_mode == "linear":
        omega = padded.index_select(-1, constant_like(_OMEGA_QUAT_INDEX, qd))
        new_quat = quat_normalize(quat + (0.5 * dt) * quat_mul(omega, quat))
    else:
        raise ValueError(f"quat_mode must be 'exp' or 'linear', got {quat_mode!r}")
    return with_root_quat(moved, new_quat)


#: [q_to - q_from (67) | rotation vector (3)] -> the tangent layout (66)
_DIFFERENCE_INDEX = torch.tensor([0, 1, 2, 67, 68, 69, *range(6, 66)])


def root_rotation_vector(q_to: torch.Tensor, q_from: torch.Tensor) -> torch.Tensor:
    """(..., 3) world-frame rotation vector of ``quat_to * quat_from^-1`` (the product with the conjugate,
    normalised, which divides out |quat_from|^2 as the inverse would)."""
    return quat_log(quat_normalize(quat_mul(root_quat(q_to), quat_conjugate(root_quat(q_from)))))


def difference(q_to: torch.Tensor, q_from: torch.Tensor) -> torch.Tensor:
    """Tangent difference (..., 66) such that ``integrate(q_from, difference(q_to, q_from), 1) == q_to``.

    The root rotation part is the world-frame rotation vector of ``quat_to * quat_from^-1`` (appendix E);
    the product with the conjugate is normalised, which divides out |quat_from|^2 as the inverse would.
    """
    rotvec = root_rotation_vector(q_to, q_from)
    linear = torch.broadcast_to(q_to - q_from, (*rotvec.shape[:-1], Q_DIM))
    return torch.cat([linear, rotvec], -1).index_select(-1, constant_like(_DIFFERENCE_INDEX, rotvec))


def midpoint(q_a: torch.Tensor, q_b: torch.Tensor) -> torch.Tensor:
    """(..., 67) the state halfway from q_a to q_b (..., 67): the position and joint angles averaged, the root
    rotation q_a's moved by half the rotation to q_b's (the slerp midpoint). Symmetric up to float rounding."""
    return integrate(q_a, 0.5 * difference(q_b, q_a), 1.0)


def product_difference(q_to: torch.Tensor, q_from: torch.Tensor) -> torch.Tensor:
    """Difference (..., 67) in the q layout, as the authors' innovation (``get_pose_diff``): position and
    joint-angle differences, and at the quaternion slots the quaternion ``quat_to * quat_from^-1`` with
    w >= 0 (x, y, z at the root-rotation slots, w at the last). Zero motion gives w = 1, not 0.
    """
    dquat = quat_mul(root_quat(q_to), quat_inverse(root_quat(q_from)))
    dquat = torch.where(dquat[..., 3:4] < 0, -dquat, dquat)
    return with_root_quat(q_to - q_from, dquat)


def without_w(d: torch.Tensor) -> torch.Tensor:
    """A :func:`product_difference` (..., 67) without its w slot (..., 66): the rotation part becomes the
    difference quaternion's vector part, sin(angle / 2) * axis."""
    return compose_qd(d[..., ROOT_POS], d[..., ROOT_QUAT_XYZ], d[..., JOINT_ANGLES])


def product_error(q_to: torch.Tensor, q_from: torch.Tensor) -> torch.Tensor:
    """(..., 66) the authors' pose error (``get_pose_error``): :func:`product_difference` without w."""
    return without_w(product_difference(q_to, q_from))


def product_update(q: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """q (..., 67) moved by a correction ``delta`` (..., 67) in the layout of :func:`product_difference`
    (the authors' ``Kalman_update``): positions and joint angles add; the root quaternion becomes
    ``normalize(quat + 0.5 * dquat * quat)`` with dquat = delta's quaternion slots, not normalised.

    With K = k I and a small rotation error of angle a, the rotation moves by k a / (2 + k) (the
    linear form moves it by about k a): the authors' update trusts an observed root rotation less.
    """
    quat = root_quat(q)
    new_quat = quat_normalize(quat + 0.5 * quat_mul(root_quat(delta), quat))
    return with_root_quat(q + delta, new_quat)


def geodesic_difference(q_to: torch.Tensor, q_from: torch.Tensor) -> torch.Tensor:
    """Difference (..., 67) in the q layout with the root rotation as a rotation vector: positions and joint
    angles subtract; the root-rotation x, y, z slots hold the world-frame rotation vector of
    ``quat_to * quat_from^-1`` (:func:`root_rotation_vector`), the w slot 0. :func:`geodesic_update` inverts it."""
    rotvec = root_rotation_vector(q_to, q_from)
    return with_root_quat(q_to - q_from, torch.cat([rotvec, torch.zeros_like(rotvec[..., :1])], -1))


def geodesic_update(q: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """q (..., 67) moved by ``delta`` (..., 67) in the layout of :func:`geodesic_difference`: positions and joint
    angles add; the root rotation turns by ``exp(delta's x, y, z slots)`` (its w slot is not read). With
    K = k I a rotation error of angle a moves by exactly k a, so K = I gives back the observation."""
    turn = quat_exp(root_quat(delta)[..., :3])
    return with_root_quat(q + delta, quat_normalize(quat_mul(turn, root_quat(q))))


# =========================================================================================
# Pinocchio boundary (numpy, float64). Pinocchio: q = [xyz, qx, qy, qz, qw, joints], v LOCAL.
# =========================================================================================
def to_pinocchio_q(q: np.ndarray) -> np.ndarray:
    """Our q (..., 67) -> Pinocchio q (..., 67) = [xyz, quat xyzw, 60 joint angles]."""
    q = np.asarray(q, dtype=np.float64)
    return np.concatenate([q[..., 0:6], q[..., 66:67], q[..., 6:66]], axis=-1)


def from_pinocchio_q(q_pin: np.ndarray) -> np.ndarray:
    """Pinocchio q (..., 67) -> our q (..., 67)."""
    q_pin = np.asarray(q_pin, dtype=np.float64)
    return np.concatenate([q_pin[..., 0:6], q_pin[..., 7:67], q_pin[..., 6:7]], axis=-1)


def root_rotation_np(q: np.ndarray) -> np.ndarray:
    """Our q (..., 67) -> root rotation matrices (..., 3, 3) (numpy float64; the quaternion is normalised).
    The same outer-product map as :func:`quat_to_matrix` (a few numpy calls: this runs every frame)."""
    q = np.asarray(q, dtype=np.float64)
    quat = q[..., _ROOT_QUAT_INDEX_NP]
    quat = quat / np.maximum(np.linalg.norm(quat, axis=-1, keepdims=True), 1e-12)
    outer = (quat[..., :, None] * quat[..., None, :]).reshape(*q.shape[:-1], 16)
    return (outer @ _QUAT_MATRIX_MAP_NP).reshape(*q.shape[:-1], 3, 3)


_ROOT_QUAT_INDEX_NP = _ROOT_QUAT_INDEX.numpy()
_QUAT_MATRIX_MAP_NP = _QUAT_MATRIX_MAP.double().numpy()


#: where the root's angular velocity in qd is expressed (``dynamics.priors.root_angular_velocity``): ``world``
#: (what the loop integrates: ``quat + 0.5 (w x quat) dt``) or ``body`` (the root frame: how RBDL's floating base,
#: a translation then a spherical joint, reads qd; the authors' priors). The linear part is world-frame in both.
ROOT_ANGULAR_FRAMES = ("world", "body")


def _check_angular(angular: str) -> None:
    if angular not in ROOT_ANGULAR_FRAMES:
        raise ValueError(f"root angular velocity frame must be one of {', '.join(ROOT_ANGULAR_FRAMES)}, "
                         f"got {angular!r}")


def _root_block(r: np.ndarray, angular: str = "world") -> np.ndarray:
    """blockdiag(R, R) (..., 6, 6) from root rotations (..., 3, 3); blockdiag(R, I) with ``angular="body"``."""
    _check_angular(angular)
    r6 = np.zeros((*r.shape[:-2], 6, 6))
    r6[..., 0:3, 0:3] = r
    r6[..., 3:6, 3:6] = r if angular == "world" else np.eye(3)
    return r6


def _rotate_root_rows(r: np.ndarray, x: np.ndarray, transpose: bool, angular: str = "world") -> np.ndarray:
    """x (..., 66) with its root linear and angular parts rotated by R (or R^T): blockdiag(R, R, I) x; with
    ``angular="body"`` the angular part is already Pinocchio's (LOCAL) and stays: blockdiag(R, I, I) x."""
    _check_angular(angular)
    if transpose:
        r = np.swapaxes(r, -1, -2)
    out = np.array(x, dtype=np.float64, copy=True)
    out[..., 0:3] = (r @ out[..., 0:3, None])[..., 0]
    if angular == "world":
        out[..., 3:6] = (r @ out[..., 3:6, None])[..., 0]
    return out


def velocity_transform(q: np.ndarray, angular: str = "world") -> np.ndarray:
    """T(q) (..., 66, 66) with ``v_pinocchio = T @ qd_ours``: blockdiag(R^T, R^T, I) (``angular="body"``:
    blockdiag(R^T, I, I)).

    Generalized forces map back with the transpose: ``tau_ours = T^T tau_pinocchio``. (The conversions
    below apply T blockwise, without forming it.)
    """
    q = np.asarray(q, dtype=np.float64)
    t = np.broadcast_to(np.eye(QD_DIM), (*q.shape[:-1], QD_DIM, QD_DIM)).copy()
    t[..., 0:6, 0:6] = np.swapaxes(_root_block(root_rotation_np(q), angular), -1, -2)
    return t


def to_pinocchio_v(q: np.ndarray, qd: np.ndarray, r: np.ndarray | None = None, angular: str = "world") -> np.ndarray:
    """Our qd (..., 66) at q -> Pinocchio's LOCAL-frame v (..., 66) (``r``: root_rotation_np(q); ``angular``:
    where qd's root angular velocity is expressed, ``ROOT_ANGULAR_FRAMES``)."""
    r = root_rotation_np(q) if r is None else r
    return _rotate_root_rows(r, qd, transpose=True, angular=angular)


def from_pinocchio_v(q: np.ndarray, v_pin: np.ndarray, r: np.ndarray | None = None, angular: str = "world"
                     ) -> np.ndarray:
    """Pinocchio LOCAL v (..., 66) -> our qd (..., 66) (``angular``: as :func:`to_pinocchio_v`)."""
    r = root_rotation_np(q) if r is None else r
    return _rotate_root_rows(r, v_pin, transpose=False, angular=angular)


def pinocchio_acceleration_offset(v_pin: np.ndarray) -> np.ndarray:
    """c (..., 66) with ``a_pinocchio = T qdd_ours + c``: the term dT/dt qd = [-w_local x v_local, 0, 0].

    Pinocchio's free-flyer acceleration is the time derivative of the LOCAL spatial velocity; for our
    world-frame linear velocities, d/dt(R^T pdot) = R^T pddot - w_local x (R^T pdot); the angular part has no
    offset in either frame (d/dt(R^T w) = R^T wdot, and a body-frame w is Pinocchio's own).
    """
    v_pin = np.asarray(v_pin, dtype=np.float64)
    c = np.zeros_like(v_pin)
    w, v = v_pin[..., 3:6], v_pin[..., 0:3]
    c[..., 0] = w[..., 2] * v[..., 1] - w[..., 1] * v[..., 2]
    c[..., 1] = w[..., 0] * v[..., 2] - w[..., 2] * v[..., 0]
    c[..., 2] = w[..., 1] * v[..., 0] - w[..., 0] * v[..., 1]
    return c


def to_pinocchio_a(q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, angular: str = "world") -> np.ndarray:
    """Our acceleration qdd (..., 66) -> Pinocchio's a (..., 66)."""
    return (to_pinocchio_v(q, qdd, angular=angular)
            + pinocchio_acceleration_offset(to_pinocchio_v(q, qd, angular=angular)))


def force_from_pinocchio(q: np.ndarray, tau_pin: np.ndarray, r: np.ndarray | None = None, angular: str = "world"
                         ) -> np.ndarray:
    """Generalized force in Pinocchio's coordinates (..., 66) -> ours: ``T^T tau_pin``."""
    # T^T = blockdiag(R, R, I) (body: blockdiag(R, I, I)), the same map as for velocities from Pinocchio
    return from_pinocchio_v(q, tau_pin, r, angular=angular)


def matrix_from_pinocchio(q: np.ndarray, m_pin: np.ndarray, r: np.ndarray | None = None,
                          out: np.ndarray | None = None, angular: str = "world") -> np.ndarray:
    """A (..., 66, 66) quadratic form in Pinocchio's velocity (mass matrix) -> ours: ``T^T M T``.

    Only the six root rows and columns change: ``rows[:6] = R6 M[:6]``, then ``cols[:6] = M[:, :6] R6^T``
    with R6 = blockdiag(R, R) (body: blockdiag(R, I)). ``out`` may be ``m_pin`` itself (in place).
    """
    r6 = _root_block(root_rotation_np(q) if r is None else r, angular)
    out = np.array(m_pin, dtype=np.float64, copy=True) if out is None else out
    if out is not m_pin:
        out[...] = m_pin
    out[..., 0:6, :] = r6 @ out[..., 0:6, :]
    out[..., :, 0:6] = out[..., :, 0:6] @ np.swapaxes(r6, -1, -2)
    return out


def jacobian_from_pinocchio(q: np.ndarray, j_pin: np.ndarray, angular: str = "world") -> np.ndarray:
    """A Jacobian (..., k, 66) w.r.t. Pinocchio's v -> w.r.t. our qd: ``J T``."""
    r6t = np.swapaxes(_root_block(root_rotation_np(q), angular), -1, -2)
    out = np.array(j_pin, dtype=np.float64, copy=True)
    out[..., :, 0:6] = out[..., :, 0:6] @ r6t
    return out


def align_quat_hemisphere(q: torch.Tensor, reference: torch.Tensor) -> torch.Tensor:
    """q (..., 67) with its root quaternion sign flipped where it points away from ``reference``'s (..., 67).

    q and -q are the same rotation; linear filters on the raw vector need consecutive quaternions in the
    same hemisphere.
    """
    quat = root_quat(q)
    dot = (quat * root_quat(reference)).sum(-1, keepdim=True)
    return with_root_quat(q, torch.where(dot < 0, -quat, quat))


@dataclass(frozen=True)
class Plausibility:
    """The physical ranges of a state: ``ok = plausibility(q)`` for q (..., 67) -> (...,) bool.

    A state is plausible when every value is finite, the root lies within ``root_radius`` metres of the
    origin, every joint angle within ``max_angle`` radians, and the root quaternion's norm within
    [``quat_norm_min``, ``quat_norm_max``]. Built from the ``plausibility`` section of the config."""

    root_radius: float
    max_angle: float
    quat_norm_min: float
    quat_norm_max: float

    @classmethod
    def from_config(cls, c) -> "Plausibility":
        return cls(float(c.root_radius), float(c.max_angle), float(c.quat_norm_min), float(c.quat_norm_max))

    def __call__(self, q: torch.Tensor) -> torch.Tensor:
        # comparisons against NaN are false, so a NaN anywhere fails one of the range tests below as well
        norm2 = root_quat(q).square().sum(-1)
        return (torch.isfinite(q).all(-1)
                & (root_position(q).square().sum(-1) <= self.root_radius ** 2)
                & (q[..., JOINT_ANGLES].abs() <= self.max_angle).all(-1)
                & (norm2 >= self.quat_norm_min ** 2) & (norm2 <= self.quat_norm_max ** 2))
