"""State layout, quaternion and Euler helpers against scipy's Rotation (an independent oracle)."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from osdbench.core import state


def _quats(rng, n):
    return Rotation.random(n, random_state=rng.integers(1 << 31)).as_quat()  # scipy: xyzw, scalar last


def test_slices_partition_the_vectors():
    q_idx = np.concatenate([np.arange(67)[s] for s in
                            (state.ROOT_POS, state.ROOT_QUAT_XYZ, state.JOINT_ANGLES, state.ROOT_QUAT_W)])
    assert sorted(q_idx) == list(range(67))
    qd_idx = np.concatenate([np.arange(66)[s] for s in (state.QD_ROOT_LIN, state.QD_ROOT_ANG, state.QD_JOINTS)])
    assert sorted(qd_idx) == list(range(66))


def test_compose_split_roundtrip(rng):
    q = torch.from_numpy(rng.normal(size=(4, 5, 67)))
    back = state.compose_q(state.root_position(q), state.root_quat(q), state.joint_angles(q))
    assert torch.equal(back, q)
    assert state.root_quat(q)[..., 3].equal(q[..., 66])


def test_quat_mul_matches_scipy(rng):
    a, b = _quats(rng, 50), _quats(rng, 50)
    ours = state.quat_mul(torch.from_numpy(a), torch.from_numpy(b)).numpy()
    ref = (Rotation.from_quat(a) * Rotation.from_quat(b)).as_quat()
    # q and -q are the same rotation
    assert np.allclose(np.abs(np.sum(ours * ref, axis=1)), 1.0, atol=1e-12)


def test_quat_inverse_and_rotate(rng):
    a = torch.from_numpy(_quats(rng, 20) * 2.5)  # not unit: inverse must still be exact
    ident = state.quat_mul(a, state.quat_inverse(a))
    assert torch.allclose(ident, torch.tensor([0.0, 0, 0, 1], dtype=torch.float64).expand_as(ident), atol=1e-12)
    u = state.quat_normalize(a)
    v = torch.from_numpy(rng.normal(size=(20, 3)))
    ref = Rotation.from_quat(u.numpy()).apply(v.numpy())
    assert np.allclose(state.quat_rotate(u, v).numpy(), ref, atol=1e-12)
    assert np.allclose(state.quat_to_matrix(u).numpy(), Rotation.from_quat(u.numpy()).as_matrix(), atol=1e-12)


def test_exp_log_against_scipy_rotvec(rng):
    rv = rng.normal(size=(100, 3))
    rv *= (rng.uniform(0, np.pi - 1e-3, 100) / np.linalg.norm(rv, axis=1))[:, None]
    rv[0] = 0.0
    rv[1] = 1e-9
    q = state.quat_exp(torch.from_numpy(rv))
    assert np.allclose(q.numpy(), Rotation.from_rotvec(rv).as_quat(), atol=1e-12)
    assert np.allclose(state.quat_log(q).numpy(), rv, atol=1e-9)
    # log of -q is the same rotation vector
    assert np.allclose(state.quat_log(-q).numpy(), rv, atol=1e-9)


def test_abs_rotation_vector_component_against_scipy(rng):
    """|rotvec_axis| of scaled, sign-flipped quaternions against scipy; NaN (never above a threshold) at
    the identity, where the true value is 0."""
    rv = rng.normal(size=(50, 3))
    rv *= (rng.uniform(1e-3, np.pi - 1e-3, 50) / np.linalg.norm(rv, axis=1))[:, None]
    quat = Rotation.from_rotvec(rv).as_quat() * rng.choice([-1.0, 1.0], size=(50, 1)) * rng.uniform(0.5, 2, (50, 1))
    for axis in range(3):
        ours = state.abs_rotation_vector_component(torch.from_numpy(quat), axis).numpy()
        assert np.allclose(ours, np.abs(rv[:, axis]), atol=1e-9)
    identity = torch.tensor([[0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0, -2.0]], dtype=torch.float64)
    assert not (state.abs_rotation_vector_component(identity, 2) > 1e-6).any()


def test_exp_is_differentiable_at_zero():
    v = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    state.quat_exp(v).sum().backward()
    assert torch.isfinite(v.grad).all()


def test_matrix_to_quat_inverse(rng):
    q = _quats(rng, 200)
    m = torch.from_numpy(Rotation.from_quat(q).as_matrix())
    back = state.matrix_to_quat(m).numpy()
    assert np.allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)


@pytest.mark.parametrize("n", [100, 5000])  # both forms: below and above state.EULER_ELEMENTWISE_MIN
def test_euler_zxy_matches_scipy_intrinsic(rng, n):
    assert (n >= state.EULER_ELEMENTWISE_MIN) == (n == 5000)
    ang = rng.uniform(-np.pi / 2 + 0.05, np.pi / 2 - 0.05, size=(n, 3))
    ours = state.euler_zxy_to_matrix(torch.from_numpy(ang)).numpy()
    ref = Rotation.from_euler("ZXY", ang).as_matrix()  # uppercase: intrinsic, R = Rz Rx Ry
    assert np.allclose(ours, ref, atol=1e-12)
    back = state.matrix_to_euler_zxy(torch.from_numpy(ref)).numpy()
    assert np.allclose(back, ang, atol=1e-9)


@pytest.mark.parametrize("mode", ["exp", "linear"])
def test_integrate_difference_roundtrip(rng, mode):
    from .conftest import random_q

    q0 = torch.from_numpy(random_q(rng, 30))
    qd = torch.from_numpy(rng.normal(size=(30, 66)) * 0.3)
    q1 = state.integrate(q0, qd, 0.04, quat_mode=mode)
    assert torch.allclose(state.root_quat(q1).norm(dim=-1), torch.ones(30, dtype=torch.float64))
    delta = state.difference(q1, q0)
    if mode == "exp":
        assert torch.allclose(delta, qd * 0.04, atol=1e-12)
    back = state.integrate(q0, delta, 1.0)
    assert torch.allclose(back, q1, atol=1e-10)


def test_world_angular_velocity_convention():
    """A world-z angular velocity turns the root about the world z axis, whatever its orientation."""
    q = state.identity_q(dtype=torch.float64)
    tilt = Rotation.from_euler("x", 0.7)
    q = state.with_root_quat(q, torch.from_numpy(tilt.as_quat()))
    qd = torch.zeros(66, dtype=torch.float64)
    qd[state.QD_ROOT_ANG] = torch.tensor([0.0, 0.0, 0.5])
    q1 = state.integrate(q, qd, 1.0)
    expect = Rotation.from_euler("z", 0.5) * tilt
    got = Rotation.from_quat(state.root_quat(q1).numpy())
    assert np.allclose((got.inv() * expect).magnitude(), 0.0, atol=1e-12)


def test_blockwise_pinocchio_conversions_equal_the_explicit_transform(rng):
    """The hot-path conversions apply T = blockdiag(R^T, R^T, I) blockwise; compare with T formed from scipy's R."""
    b = 6
    quat = _quats(rng, b)
    q = rng.normal(size=(b, 67))
    q[:, 3:6], q[:, 66] = quat[:, :3] * 1.7, quat[:, 3] * 1.7  # not unit: the rotation is of the normalised one
    r = Rotation.from_quat(quat).as_matrix()
    t = np.tile(np.eye(66), (b, 1, 1))
    t[:, 0:3, 0:3] = t[:, 3:6, 3:6] = np.swapaxes(r, 1, 2)
    assert np.allclose(state.velocity_transform(q), t, atol=1e-12)
    a = rng.normal(size=(b, 66, 66))
    m = a @ np.swapaxes(a, 1, 2)
    assert np.allclose(state.matrix_from_pinocchio(q, m), np.swapaxes(t, 1, 2) @ m @ t, atol=1e-10)
    m_copy = m.copy()
    state.matrix_from_pinocchio(q, m_copy, out=m_copy)  # in place gives the same
    assert np.allclose(m_copy, np.swapaxes(t, 1, 2) @ m @ t, atol=1e-10)
    j = rng.normal(size=(b, 2, 3, 66))
    assert np.allclose(state.jacobian_from_pinocchio(q[:, None], j), j @ t[:, None], atol=1e-12)
    tau, qd = rng.normal(size=(b, 66)), rng.normal(size=(b, 66))
    assert np.allclose(state.force_from_pinocchio(q, tau), (np.swapaxes(t, 1, 2) @ tau[..., None])[..., 0])
    assert np.allclose(state.to_pinocchio_v(q, qd), (t @ qd[..., None])[..., 0])
    v = state.to_pinocchio_v(q, qd)
    assert np.allclose(state.pinocchio_acceleration_offset(v)[:, :3], -np.cross(v[:, 3:6], v[:, 0:3]))


def test_product_difference_and_update_against_scipy(rng):
    """The authors' innovation (quaternion product, w >= 0) and Kalman update (quat + 0.5 dquat * quat)."""
    n = 30
    a, b = _quats(rng, n), _quats(rng, n)
    q_to = state.compose_q(torch.from_numpy(rng.normal(size=(n, 3))), torch.from_numpy(a),
                           torch.from_numpy(rng.normal(size=(n, 60))))
    q_from = state.compose_q(torch.from_numpy(rng.normal(size=(n, 3))), torch.from_numpy(b),
                             torch.from_numpy(rng.normal(size=(n, 60))))
    d = state.product_difference(q_to, q_from)
    ref = (Rotation.from_quat(a) * Rotation.from_quat(b).inv()).as_quat()
    ref = np.where(ref[:, 3:] < 0, -ref, ref)
    assert np.allclose(state.root_quat(d).numpy(), ref, atol=1e-12)
    assert torch.allclose(d[..., state.ROOT_POS], q_to[..., state.ROOT_POS] - q_from[..., state.ROOT_POS])
    e = state.product_error(q_to, q_from)
    assert e.shape == (n, 66) and np.allclose(e[:, state.QD_ROOT_ANG].numpy(), ref[:, :3], atol=1e-12)
    # a full correction (delta = the difference) lands on the target rotation: quat + 0.5 dq quat with
    # dq = (v, w) is proportional to quat + 0.5 * (target - ...) -- hand-worked: for quat = identity and
    # dq = rotation by angle a about z, the result is the rotation by 2 atan(0.5 sin(a/2) / (1 + 0.5 cos(a/2)))
    ident = state.identity_q(1)
    angle = 0.7
    target = state.with_root_quat(ident, torch.tensor([[0.0, 0.0, np.sin(angle / 2), np.cos(angle / 2)]]))
    moved = state.product_update(ident, state.product_difference(target, ident))
    got = 2 * np.arctan2(moved[0, 5].item(), moved[0, 66].item())
    want = 2 * np.arctan(0.5 * np.sin(angle / 2) / (1 + 0.5 * np.cos(angle / 2)))
    assert abs(got - want) < 1e-12
    # no correction leaves q unchanged; positions and joint angles add
    assert torch.allclose(state.product_update(q_to, torch.zeros_like(q_to)), state.normalize_root_quat(q_to))
    step = torch.from_numpy(rng.normal(size=(n, 67)))
    out = state.product_update(q_to, step)
    assert torch.allclose(out[..., state.JOINT_ANGLES], q_to[..., state.JOINT_ANGLES] + step[..., state.JOINT_ANGLES])


def test_log_gradient_at_the_identity_is_twice_the_identity():
    """Hand-worked: log(v, w) ~ 2 v / w near v = 0, so d log / d v = 2 I at (0, 0, 0, 1) and -2 I at -1."""
    for w, sign in ((1.0, 1.0), (-1.0, -1.0)):
        q = torch.tensor([0.0, 0.0, 0.0, w], dtype=torch.float64)
        jac = torch.autograd.functional.jacobian(state.quat_log, q)
        assert torch.allclose(jac[:, :3], sign * 2.0 * torch.eye(3, dtype=torch.float64))
        assert torch.allclose(jac[:, 3], torch.zeros(3, dtype=torch.float64))
