"""Character, rigid-body priors and torch FK against Pinocchio itself (the oracle)."""

import components
import numpy as np
import pinocchio as pin
import pytest
import torch

from osdbench.core import state
from osdbench.core.skeleton import JOINT_KEYPOINT, JOINT_NAMES, Skeleton
from osdbench.simulators import rigid_body as rb
from osdbench.simulators.character import Character, load_urdf
from osdbench.simulators.kinematics import ForwardKinematics, forward_kinematics

from .conftest import random_q


def test_model_dimensions_and_mass(character):
    assert (character.model.nq, character.model.nv) == (67, 66)
    assert abs(character.total_mass - 69.5) / 69.5 < 0.01
    # the authors' convention adds 1e-5 kg per revolute link (60 of them); the shape convention adds nothing
    assert abs(character.total_mass - Skeleton().total_mass - 60 * 1e-5) < 1e-9
    assert abs(Character(inertia="shapes").total_mass - Skeleton().total_mass) < 1e-9


@pytest.mark.parametrize("frames", [128, 300])  # below / above kinematics.LEVELWISE_MIN_FRAMES: both schemes
def test_fk_matches_pinocchio_frames(character, rng, frames):
    from osdbench.simulators import kinematics

    assert (frames >= kinematics.LEVELWISE_MIN_FRAMES) == (frames == 300)
    q = random_q(rng, frames, angle=np.pi)
    ref = rb.keypoint_positions(character, q)
    ours = forward_kinematics(torch.from_numpy(q), torch.from_numpy(character.skeleton.offsets)).numpy()
    assert ours.shape == (frames, 26, 3)
    assert np.abs(ours - ref).max() <= 1e-6
    feet = (3, 4, 5, 8, 9, 10)  # a subset walks only its ancestors
    sub = forward_kinematics(torch.from_numpy(q), torch.from_numpy(character.skeleton.offsets), keypoints=feet)
    assert sub.shape == (frames, 6, 3) and np.abs(sub.numpy() - ref[:, list(feet)]).max() <= 1e-6
    hand = forward_kinematics(torch.from_numpy(q), torch.from_numpy(character.skeleton.offsets), keypoints=(22,))
    assert np.abs(hand.numpy() - ref[:, [22]]).max() <= 1e-6


def test_fk_scaled_skeleton_and_leading_dims(rng):
    char = Character(Skeleton.scaled(1.07))
    q = random_q(rng, 12)
    fk = ForwardKinematics(char.skeleton).double()
    ours = fk(torch.from_numpy(q).reshape(3, 4, 67)).reshape(12, 26, 3).numpy()
    assert np.abs(ours - rb.keypoint_positions(char, q)).max() <= 1e-6


def test_fk_is_differentiable(rng):
    q = torch.from_numpy(random_q(rng, 4)).requires_grad_()
    fk = ForwardKinematics(learn_bone_lengths=True).double()
    fk(q).square().sum().backward()
    assert torch.isfinite(q.grad).all() and q.grad.abs().sum() > 0
    assert fk.log_scale.grad is not None


def test_mass_matrix_spd(character, rng):
    m = rb.mass_matrix(character, random_q(rng, 50, angle=1.0))
    assert m.shape == (50, 66, 66)
    assert np.abs(m - np.swapaxes(m, 1, 2)).max() < 1e-10
    assert np.linalg.eigvalsh(m).min() > 0


def test_equation_of_motion_matches_rnea(character, rng):
    """M(q) qdd + h(q, qd) == rnea(q, v, a) through the layout and frame conversions."""
    n = 40
    q = random_q(rng, n)
    qd = rng.normal(size=(n, 66))
    qdd = rng.normal(size=(n, 66))
    lhs = np.einsum("bij,bj->bi", rb.mass_matrix(character, q), qdd) + rb.nonlinear_effects(character, q, qd)
    q_pin = state.to_pinocchio_q(q)
    v_pin = state.to_pinocchio_v(q, qd)
    a_pin = state.to_pinocchio_a(q, qd, qdd)
    tau_pin = np.stack([pin.rnea(character.model, character.data, q_pin[i], v_pin[i], a_pin[i]).copy()
                        for i in range(n)])
    rhs = state.force_from_pinocchio(q, tau_pin)
    assert np.abs(lhs - rhs).max() <= 1e-8 * np.abs(rhs).max()


def test_world_frame_acceleration_is_physical(character):
    """Free fall: with no forces, qdd = -M^-1 h must be (0, 0, -9.81) on the root, any orientation/spin."""
    q = state.identity_q(1, dtype=torch.float64).numpy()
    q[0, state.ROOT_QUAT_XYZ] = [0.3, -0.2, 0.1]
    q[0, state.ROOT_QUAT_W] = np.sqrt(1 - 0.14)
    qd = np.zeros((1, 66))
    qd[0, state.QD_ROOT_LIN] = [1.0, 2.0, 0.5]
    qd[0, state.QD_ROOT_ANG] = [0.0, 0.0, 0.0]
    m = rb.mass_matrix(character, q)
    h = rb.nonlinear_effects(character, q, qd)
    qdd = -np.linalg.solve(m, h[..., None])[..., 0]
    assert np.allclose(qdd[0, state.QD_ROOT_LIN], [0, 0, -9.81], atol=1e-9)
    assert np.allclose(qdd[0, 3:], 0, atol=1e-9)


def test_gravity_equals_h_at_zero_velocity(character, rng):
    q = random_q(rng, 20)
    g = rb.gravity(character, q)
    h0 = rb.nonlinear_effects(character, q, np.zeros((20, 66)))
    assert np.abs(g - h0).max() < 1e-10
    # the root-translation part of gravity is the total weight along +z (h = -(external) gravity force)
    assert np.allclose(g[:, state.QD_ROOT_LIN], [0, 0, 9.81 * character.total_mass], atol=1e-8)


def test_velocity_convention_integrates_like_pinocchio(character, rng):
    """Finite difference: our integrate(q, qd dt) equals pin.integrate(q_pin, v_pin dt) to O(dt^2)."""
    n, dt = 20, 1e-5
    q = random_q(rng, n)
    qd = rng.normal(size=(n, 66))
    ours = state.to_pinocchio_q(state.integrate(torch.from_numpy(q), torch.from_numpy(qd), dt).numpy())
    q_pin = state.to_pinocchio_q(q)
    v_pin = state.to_pinocchio_v(q, qd)
    ref = np.stack([pin.integrate(character.model, q_pin[i], v_pin[i] * dt) for i in range(n)])
    err = np.abs(ours - ref).max()
    assert err < 1e-3 * dt  # first-order agreement; a frame mix-up gives O(dt) errors
    wrong = np.stack([pin.integrate(character.model, q_pin[i], qd[i] * dt) for i in range(n)])
    assert np.abs(ours - wrong).max() > 10 * err


def test_center_of_mass_and_contact_jacobians(character, rng):
    n = 10
    q = random_q(rng, n)
    com = rb.center_of_mass(character, q)
    # oracle: mass-weighted mean of the segment centres placed by the torch FK frames
    pos, rot = forward_kinematics(torch.from_numpy(q), torch.from_numpy(character.skeleton.offsets),
                                  return_rotations=True)
    total = np.zeros((n, 3))
    for seg in character.skeleton.segments:
        k = 0 if seg.joint < 0 else JOINT_KEYPOINT[seg.joint]
        c = pos[:, k] + (rot[:, k] @ torch.tensor(seg.center, dtype=torch.float64))
        total += seg.mass * c.numpy()
    # the authors' convention: plus 1e-5 kg at each of the 3 revolute joints of every body joint
    for j in range(len(JOINT_NAMES)):
        total += 3 * 1e-5 * pos[:, JOINT_KEYPOINT[j]].numpy()
    assert np.abs(com - total / character.total_mass).max() < 1e-9
    jac = rb.contact_jacobians(character, q)
    assert jac.shape == (n, 2, 3, 3, 66)
    qd = rng.normal(size=(n, 66))
    eps = 1e-6
    off = torch.from_numpy(character.skeleton.offsets)
    p0 = forward_kinematics(torch.from_numpy(q), off)
    p1 = forward_kinematics(state.integrate(torch.from_numpy(q), torch.from_numpy(qd), eps), off)
    fd = ((p1 - p0) / eps).numpy()[:, [3, 4, 5, 8, 9, 10]].reshape(n, 2, 3, 3)
    assert np.abs(np.einsum("bfpkd,bd->bfpk", jac, qd) - fd).max() < 1e-4


def test_com_of_rest_pose_is_between_the_hips(character):
    q = state.identity_q(1, dtype=torch.float64).numpy()
    com = rb.center_of_mass(character, q)[0]
    assert abs(com[0]) < 1e-9  # left/right symmetric
    assert 0.0 < com[2] < 0.5  # above the pelvis, below the chest


def test_priors_pool_matches_serial(character, rng):
    q = random_q(rng, 16)
    qd = rng.normal(size=(16, 66))
    m, h, com = rb.PriorsPool(character, n_threads=2).mass_bias_and_com(q, qd)
    assert np.allclose(m, rb.mass_matrix(character, q), atol=1e-12)
    assert np.allclose(h, rb.nonlinear_effects(character, q, qd), atol=1e-12)
    # the centre of mass read from crba's composite inertia equals Pinocchio's centerOfMass
    assert np.allclose(com, rb.center_of_mass(character, q), atol=1e-12)


@pytest.mark.parametrize("eps", [0.0, 1e-2])
def test_pool_inverse_is_the_inverse_of_the_regularised_mass_matrix(character, rng, eps):
    """(M + eps I)^-1 from Pinocchio's computeMinverse (armature eps) against numpy's inverse of the pool's
    own M + eps I, at random root rotations (the frame conversion of an inverse is checked too)."""
    q = random_q(rng, 5)
    qd = rng.normal(size=(5, 66))
    m, h, com, m_inv = rb.PriorsPool(character, inverse_regularization=eps).priors(q, qd)
    expect = np.linalg.inv(m + eps * np.eye(66))
    assert np.allclose(m_inv, expect, rtol=1e-9, atol=1e-9 * np.abs(expect).max())
    assert np.allclose(m_inv, np.swapaxes(m_inv, -1, -2), atol=1e-12)
    assert np.allclose(m, rb.mass_matrix(character, q), atol=1e-12)  # M itself without the armature
    assert rb.PriorsPool(character).priors(q, qd)[3] is None


def test_step_with_pinocchio_inverse_equals_the_cholesky_one():
    """The dynamics' velocity update with (M + eps I)^-1 from the priors equals the one that factorises M."""
    # (the constructor defaults this test was written with: kp ceilings [30, 14, 1.9], fixed sub-step error,
    # exponential quaternion integration, h at the full velocity)
    dyn = components.dynamics("pd_inertia_bias", "dynamics.gains.kp_ceiling=[30,14,1.9]",
                              "dynamics.integration.substep_error=fixed", "dynamics.integration.quat_mode=exp",
                              "dynamics.priors.bias_velocity_scale=1.0").double()
    g = torch.Generator().manual_seed(0)
    q = state.identity_q(2, dtype=torch.float64)
    q[:, 6:66] = 0.3 * torch.randn(2, 60, generator=g, dtype=torch.float64)
    q[:, 3:6], q[:, 66] = torch.tensor([0.2, -0.1, 0.3]), 0.9
    q = state.normalize_root_quat(q)
    qd = 0.2 * torch.randn(2, 66, generator=g, dtype=torch.float64)
    m, h, _, m_inv = dyn.priors.step(dyn.priors.host_state(q, qd))
    kp, kd = dyn.gains(torch.randn(2, 132, generator=g, dtype=torch.float64))
    lam = torch.randn(2, 66, generator=g, dtype=torch.float64)
    m_bias = 1e-3 * torch.randn(2, 66, 66, generator=g, dtype=torch.float64)
    m_bias = m_bias + m_bias.transpose(-1, -2)
    target = state.normalize_root_quat(q + 0.05)
    ours = dyn.velocity_update(q, target, qd, kp, kd, m, h, lam, m_bias, 0.04, m_inv=m_inv)
    ref = dyn.velocity_update(q, target, qd, kp, kd, m, h, lam, m_bias, 0.04)
    for a, b in zip(ours, ref):
        assert torch.allclose(a, b, rtol=1e-8, atol=1e-8)
    assert torch.allclose(m_inv, torch.linalg.inv(m + dyn.priors.eps * torch.eye(66, dtype=torch.float64)), atol=1e-9)
    wrong = dyn.velocity_update(q, target, qd, kp, kd, m, h, lam, m_bias, 0.04, m_inv=2 * m_inv)
    assert not torch.allclose(wrong[0], ref[0], rtol=1e-3)  # the given inverse is the one applied


def test_gains_are_the_group_ceilings_times_a_sigmoid():
    """kp, kd from the PD head's (B, 132) output, hand-worked: ceiling of the dof's group x sigmoid(x / T)."""
    dyn = components.dynamics("pd", "dynamics.gains.kp_ceiling=[30,14,1.9]", "dynamics.gains.kd_ceiling=[1.5,0.1,0.05]",
                              "dynamics.gains.temperature=2.0")
    raw = torch.zeros(1, 132)
    raw[0, 0], raw[0, 66 + 10] = 2.0, -4.0  # kp of root x; kd of a joint
    kp, kd = dyn.gains(raw)
    assert kp.shape == kd.shape == (1, 66)
    assert torch.isclose(kp[0, 0], torch.tensor(30.0 / (1 + np.exp(-1.0))).float())
    assert torch.isclose(kp[0, 4], torch.tensor(14.0 * 0.5))  # root rotation group, raw 0
    assert torch.isclose(kd[0, 10], torch.tensor(0.05 / (1 + np.exp(2.0))).float())
    assert torch.isclose(kd[0, 1], torch.tensor(1.5 * 0.5))


def test_urdf_roundtrip(character, rng, tmp_path):
    path = character.export_urdf(tmp_path / "proxy.urdf")
    model = load_urdf(path)
    assert model.nq == 67 and model.nv == 66
    assert abs(pin.computeTotalMass(model) - character.total_mass) < 1e-6
    # map velocity indices by joint name (the URDF parser may order siblings differently)
    perm = [0, 1, 2, 3, 4, 5]
    for name in JOINT_NAMES:
        for ax in "zxy":
            perm.append(model.idx_vs[model.getJointId(f"{name}_{ax}")])
    perm = np.array(perm)
    qperm = np.concatenate([np.arange(7), 1 + perm[6:]])
    data = model.createData()
    for qp in state.to_pinocchio_q(random_q(rng, 10)):
        m_ref = rb.pinocchio_mass_matrix(character, qp)
        q_urdf = np.empty(67)
        q_urdf[qperm] = qp
        m = pin.crba(model, data, q_urdf)
        m = np.triu(m) + np.triu(m, 1).T
        assert np.abs(m[np.ix_(perm, perm)] - m_ref).max() < 1e-9


def test_authors_inertia_convention_on_the_mass_matrix():
    """Hand-worked M(q) entries at the rest pose under the authors' URDF convention.

    The head's last revolute joint (Y, the forward axis through the head joint) moves its own link
    (1e-5 kg at the axis, diag(0.1)) and the head segment (6.64 kg at its centre c, diag(0.1)):
    M = 0.1 + 0.1 + m (c_x^2 + c_z^2). Its first joint (Z) moves all three links and the segment.
    """
    from osdbench.core.skeleton import JOINT_NAMES

    char = Character(inertia="authors")
    head = next(s for s in Skeleton().segments if s.joint == JOINT_NAMES.index("head"))
    c = np.asarray(head.center)
    m = pin.crba(char.model, char.model.createData(), pin.neutral(char.model))
    m = np.triu(m) + np.triu(m, 1).T
    y_dof = 6 + 3 * JOINT_NAMES.index("head") + 2
    z_dof = y_dof - 2
    assert np.isclose(m[y_dof, y_dof], 0.2 + head.mass * (c[0] ** 2 + c[2] ** 2))
    assert np.isclose(m[z_dof, z_dof], 0.4 + head.mass * (c[0] ** 2 + c[1] ** 2))
    # no distal body is tiny any more: the smallest diagonal entry is at least one link's 0.1 kg m^2
    assert np.diag(m)[6:].min() >= 0.1 and np.diag(pin.crba(Character(inertia="shapes").model,
                                                         Character(inertia="shapes").model.createData(),
                                                         pin.neutral(char.model)))[6:].min() < 1e-3
    with pytest.raises(ValueError, match="character.inertia must be one of authors, shapes"):
        Character(inertia="nope")


def test_authors_dynamics_fall_like_pinocchio_aba():
    """joint_control=authors, no PD, no contact, at rest: qdd = M^-1 clamp(-h) = Pinocchio's forward
    dynamics (ABA) under gravity; at the identity root rotation and zero velocity the frames coincide."""
    dyn = components.dynamics("pd", "dynamics.priors.mass_regularization=0.0")
    q = state.identity_q(1, dtype=torch.float64)
    q[0, 2] = 0.9
    qd = torch.zeros(1, 66, dtype=torch.float64)
    m, h = dyn.priors.mass_and_bias(dyn.priors.host_state(q, qd))
    zero = torch.zeros(1, 66, dtype=torch.float64)
    qdd = dyn.law.acceleration(zero, qd, zero, zero, m, h, zero, None)
    model = dyn.character.model
    expect = pin.aba(model, model.createData(), state.to_pinocchio_q(q.numpy())[0], np.zeros(66), np.zeros(66))
    assert np.allclose(qdd.numpy()[0], expect, atol=1e-8)
    assert np.isclose(qdd[0, 2].item(), -9.81, atol=1e-6)  # the free body falls at g


def test_untrained_authors_loop_stays_bounded_on_the_smoke_set():
    """The untrained system with the authors' dynamics (defaults) over smoke windows: finite, no blow-up."""
    from osdbench.data.datamodule import MotionDataModule
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    cfg = compose(["profile=smoke"])
    dm = MotionDataModule(cfg)
    dm.setup()
    system = OSDSystem.from_config(cfg).eval()
    obs = dm.test_set.tensors["observation"][:8]
    with torch.no_grad():
        out = system.rollout(obs)
    assert torch.isfinite(out["q"]).all() and torch.isfinite(out["qdd"]).all()
    drift = (out["q"][..., :3] - obs[..., :3]).norm(dim=-1).max()
    assert drift < 0.5, drift  # the root stays within half a metre of the observation over the window


def test_fk_rotations_match_pinocchio_frames(character, rng):
    """return_rotations: each keypoint frame's world rotation, against Pinocchio's oMf."""
    q = random_q(rng, 6, angle=np.pi)
    _, rot = forward_kinematics(torch.from_numpy(q), torch.from_numpy(character.skeleton.offsets),
                                return_rotations=True)
    data = character.model.createData()
    for b in range(len(q)):
        pin.framesForwardKinematics(character.model, data, state.to_pinocchio_q(q[b]))
        ref = np.stack([data.oMf[fid].rotation for fid in character.keypoint_frame_ids])
        assert np.abs(rot[b].numpy() - ref).max() <= 1e-12


def test_fk_schemes_agree_on_rotations_per_sequence_bones_and_gradients(rng, monkeypatch):
    """Level by level (large batches) and pointer doubling (small ones) are the same products in another
    order: positions, frame rotations, per-sequence bones (B, 1, 26, 3) and gradients to rounding."""
    from osdbench.simulators import kinematics

    q = torch.from_numpy(random_q(rng, 300, angle=np.pi)).reshape(3, 100, 67)
    fk = ForwardKinematics(learn_bone_lengths=True).double()
    subject = torch.from_numpy(rng.normal(0, 0.05, (3, 26)))

    def run(min_frames):
        monkeypatch.setattr(kinematics, "LEVELWISE_MIN_FRAMES", min_frames)
        qq = q.clone().requires_grad_()
        offsets = fk.offsets_for(subject, 3)
        pos, rot = forward_kinematics(qq, offsets, return_rotations=True)
        sub = forward_kinematics(qq, offsets, keypoints=(17, 5))
        (pos.square().sum() + rot.sum() + sub.sum()).backward()
        return pos.detach(), rot.detach(), sub.detach(), qq.grad

    for a, b in zip(run(1), run(10 ** 9)):
        assert torch.allclose(a, b, atol=1e-12, rtol=0)
