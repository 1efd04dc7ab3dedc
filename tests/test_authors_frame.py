"""The authors' conventions, by hand-worked cases (CI has no snapshot of their code; tools/authors_parity.py runs it):
their body frame and Euler axes, RBDL's floating base (Pinocchio stand-in, a second construction), a URDF of their
structure read into our character, the root PD error form, the priors' root-frame angular velocity, the two
sigmoid temperatures and the per-coordinate gain ceilings."""

from __future__ import annotations

import math

import components
import numpy as np
import pinocchio as pin
import pytest
import torch

from osdbench.core import state
from osdbench.core.authors_frame import AUTHORS_TO_OURS, from_authors, to_authors, velocity_map
from osdbench.core.skeleton import JOINT_KEYPOINT, JOINT_NAMES, KEYPOINT_JOINT, KEYPOINT_PARENTS, Skeleton
from osdbench.simulators.character import Character
from osdbench.simulators.floating_base import FloatingBaseBody
from osdbench.simulators.integration import PD_ERRORS
from osdbench.simulators.kinematics import forward_kinematics
from osdbench.simulators.pd_gains import PDGains
from osdbench.simulators.rigid_body import PriorsPool, keypoint_positions

from .conftest import random_q

A = np.array(AUTHORS_TO_OURS)


def write_authors_urdf(path, intermediate_inertia: float = 0.1):
    """A URDF of the authors' structure, written from the URDF format's definition (links, revolute joints with an
    origin and an axis, inertials): our skeleton's placements and segments turned into their body frame (x left,
    y up, z forward), each ball joint three revolute joints about z, x, y; the z and x links 1e-5 kg with
    ``intermediate_inertia`` kg m^2, the y link carrying the segment (its mass at its centre, 0.1 kg m^2)."""
    sk = Skeleton()
    offsets = sk.offsets
    segs = {s.joint: s for s in sk.segments}
    out = ['<?xml version="1.0"?>', '<robot name="authors_structure">']

    def link(name, mass, com, inertia):
        c = A.T @ np.asarray(com, dtype=float)
        out.append(f'<link name="{name}"><inertial><origin xyz="{c[0]:.12g} {c[1]:.12g} {c[2]:.12g}" rpy="0 0 0"/>'
                   f'<mass value="{mass:.12g}"/><inertia ixx="{inertia}" ixy="0" ixz="0" iyy="{inertia}" iyz="0" '
                   f'izz="{inertia}"/></inertial></link>')

    link("Pelvis", segs[-1].mass, segs[-1].center, 0.1)
    body = {-1: "Pelvis"}
    for j, name in enumerate(JOINT_NAMES):
        kp = JOINT_KEYPOINT[j]
        parent = body[KEYPOINT_JOINT[KEYPOINT_PARENTS[kp]]]
        xyz = A.T @ offsets[kp]
        for axis, unit in (("z", "0 0 1"), ("x", "1 0 0"), ("y", "0 1 0")):
            child = f"j{j:02d}_{name}_r{axis}"  # sorted as written: q's joint order is ours
            seg = segs.get(j) if axis == "y" else None
            if seg is None:
                link(child, 1e-5, (0, 0, 0), intermediate_inertia if axis != "y" else 0.1)
            else:
                link(child, seg.mass, seg.center, 0.1)
            out.append(f'<joint name="{child}" type="revolute"><parent link="{parent}"/><child link="{child}"/>'
                       f'<origin xyz="{xyz[0]:.12g} {xyz[1]:.12g} {xyz[2]:.12g}" rpy="0 0 0"/><axis xyz="{unit}"/>'
                       '<limit lower="-3.2" upper="3.2" effort="1000" velocity="100"/></joint>')
            parent, xyz = child, np.zeros(3)
        body[j] = parent
    out.append("</robot>")
    path.write_text("\n".join(out))
    return path


@pytest.fixture(scope="module")
def authors_urdf(tmp_path_factory):
    return write_authors_urdf(tmp_path_factory.mktemp("urdf") / "authors_structure.urdf")


# ---- the body frame ---------------------------------------------------------------------------------------
def test_the_change_of_frame_keeps_the_pose_and_inverts(rng):
    q = torch.from_numpy(random_q(rng, 16, angle=1.0))
    theirs = to_authors(q)
    assert torch.allclose(state.align_quat_hemisphere(from_authors(theirs), q), q, atol=1e-10)
    # the same pose: our keypoints from our numbers, and from theirs read on their frame's offsets
    offsets = torch.from_numpy(Skeleton().offsets)
    ours = forward_kinematics(q, offsets)
    r_root = state.quat_to_matrix(state.root_quat(theirs))
    rel = forward_kinematics(state.compose_q(torch.zeros_like(q[:, :3]), torch.tensor([0.0, 0, 0, 1]).double()
                                             .expand(16, 4), state.joint_angles(theirs).reshape(16, 60)),
                             offsets @ torch.from_numpy(A))  # their frame's offsets: A^T v, as row vectors v A
    world = state.root_position(q)[:, None] + rel @ r_root.transpose(-1, -2)
    assert torch.allclose(world, ours, atol=1e-9)
    # and the same 60 numbers are not the same pose (a swapped frame would pass the identity above, not this)
    assert (forward_kinematics(theirs, offsets) - ours).norm(dim=-1).max() > 0.1


def test_their_first_euler_angle_turns_about_the_forward_axis():
    q = state.identity_q(1, dtype=torch.float64)
    q[0, 6] = 0.3  # our first angle of the first joint (left hip): about our z, vertical
    theirs = to_authors(q)
    hip = state.joint_angles(theirs).reshape(20, 3)[0]
    # about their y (vertical), their third angle: (0, 0, 0.3)
    assert torch.allclose(hip, torch.tensor([0.0, 0.0, 0.3], dtype=torch.float64), atol=1e-12)


def test_velocity_map_is_the_derivative_of_the_change_of_coordinates(rng):
    qt = to_authors(torch.from_numpy(random_q(rng, 3, angle=0.8)))
    jac = velocity_map(qt)
    d = torch.zeros(3, 67, dtype=torch.float64)
    d[:, state.JOINT_ANGLES] = torch.randn(3, 60, dtype=torch.float64)
    e = 1e-6
    num = (state.joint_angles(from_authors(qt + e * d)) - state.joint_angles(from_authors(qt - e * d))) / (2 * e)
    assert torch.allclose(num.reshape(3, 60), (jac[:, 6:, 6:] @ d[:, 6:66, None])[..., 0], atol=1e-7)
    assert torch.allclose(jac[:, 3:6, 3:6], torch.from_numpy(A).expand(3, 3, 3))


# ---- RBDL's floating base, and a second construction ------------------------------------------------------
def test_floating_base_hand_cases(authors_urdf, rng):
    body = FloatingBaseBody(authors_urdf)
    assert (body.q_size, body.qdot_size) == (67, 66)
    mass = Skeleton().total_mass + 40 * 1e-5 + 20 * 1e-5 * 0  # 40 intermediate links of 1e-5 kg
    assert abs(body.total_mass - mass) < 1e-9
    for q in random_q(rng, 4):
        m = body.mass_matrix(q)
        assert np.allclose(m, m.T) and np.linalg.eigvalsh(m).min() > 0
        assert np.allclose(m[:3, :3], body.total_mass * np.eye(3))            # the translational block: m I
        h = body.nonlinear_effects(q, np.zeros(66))
        assert np.allclose(h[:3], [0.0, 0.0, body.total_mass * 9.81])        # m g at rest, world z
        com, total = body.center_of_mass(q)
        # the root-rotation rows: the moment of gravity about the root, in the root frame
        r = state.root_rotation_np(q)
        moment = np.cross(com - q[:3], [0.0, 0.0, total * 9.81])
        assert np.allclose(h[3:6], r.T @ moment, atol=1e-9)


def test_floating_base_equals_a_free_flyer_with_its_linear_velocity_in_the_world(authors_urdf, rng):
    body = FloatingBaseBody(authors_urdf)
    ff = pin.buildModelFromUrdf(str(authors_urdf), pin.JointModelFreeFlyer())
    ff.gravity.linear = np.array([0.0, 0.0, -9.81])
    data = ff.createData()
    for q in random_q(rng, 3):
        qd = rng.normal(size=66)
        r = state.root_rotation_np(q)
        t = np.eye(66)
        t[:3, :3] = r.T                                          # v_free-flyer = T qd: linear into the root frame
        q_pin = state.to_pinocchio_q(q)
        m = pin.crba(ff, data, q_pin)
        m = np.triu(m) + np.triu(m, 1).T
        assert np.allclose(body.mass_matrix(q), t.T @ m @ t, atol=1e-10)
        v = t @ qd
        a = np.zeros(66)
        a[:3] = -np.cross(v[3:6], v[:3])                         # d/dt (R^T v_world) at zero world acceleration
        assert np.allclose(body.nonlinear_effects(q, qd), t.T @ pin.rnea(ff, data, q_pin, v, a), atol=1e-9)


# ---- a URDF read into our character -----------------------------------------------------------------------
def test_urdf_character_has_the_bodies_of_the_urdf_at_the_same_pose(authors_urdf, rng):
    body = FloatingBaseBody(authors_urdf)
    char = Character(urdf=authors_urdf)
    assert abs(char.total_mass - body.total_mass) < 1e-12
    q = torch.from_numpy(random_q(rng, 4))
    qt = to_authors(q).numpy()
    pool = PriorsPool(char, root_angular_velocity="body")
    m, g, com, _ = pool.priors(q.numpy(), np.zeros((4, 66)), inverse=False)
    jac = velocity_map(torch.from_numpy(qt)).numpy()
    for b in range(4):
        assert np.allclose(com[b], body.center_of_mass(qt[b])[0], atol=1e-12)
        assert np.allclose(jac[b].T @ g[b], body.nonlinear_effects(qt[b], np.zeros(66)), atol=1e-9)
    # and our keypoints where the URDF's joints are
    assert np.abs(keypoint_positions(char, q.numpy()) - keypoint_positions(Character(), q.numpy())).max() < 1e-9


def test_mass_matrix_agrees_once_the_intermediate_links_turn_no_inertia(tmp_path, rng):
    """Their z and x links carry rotational inertia that turns with one Euler rate about an axis our chains do not
    share: with it zero, M in their coordinates is J^T M_ours J."""
    urdf = write_authors_urdf(tmp_path / "bare.urdf", intermediate_inertia=0.0)
    body, pool = FloatingBaseBody(urdf), PriorsPool(Character(urdf=urdf), root_angular_velocity="body")
    q = torch.from_numpy(random_q(rng, 3))
    qt = to_authors(q)
    m = pool.priors(q.numpy(), np.zeros((3, 66)), inverse=False)[0]
    jac = velocity_map(qt).numpy()
    for b in range(3):
        theirs = body.mass_matrix(qt[b].numpy())
        assert np.abs(jac[b].T @ m[b] @ jac[b] - theirs).max() < 1e-9 * np.abs(theirs).max()


def test_a_urdf_of_another_structure_is_refused_in_one_line(tmp_path):
    path = tmp_path / "two_links.urdf"
    path.write_text('<robot name="r"><link name="a"/><link name="b"/><joint name="j" type="revolute"><parent '
                    'link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" '
                    'velocity="1"/></joint></robot>')
    with pytest.raises(ValueError, match=r"two_links.urdf: 1 revolute joints, expected 60"):
        Character(urdf=path)
    with pytest.raises(FileNotFoundError, match="no such URDF file"):
        Character(urdf=tmp_path / "missing.urdf")


# ---- the priors' root angular velocity frame --------------------------------------------------------------
def test_priors_in_the_root_frame_are_the_world_ones_with_w_world_equal_r_w_body(character, rng):
    q = random_q(rng, 4)
    qd = rng.normal(size=(4, 66))
    world, body = (PriorsPool(character, root_angular_velocity=f) for f in ("world", "body"))
    m_w, h_w, _, _ = world.priors(q, np.zeros_like(qd), inverse=False)
    m_b, _, _, _ = body.priors(q, np.zeros_like(qd), inverse=False)
    r = state.root_rotation_np(q)
    s = np.broadcast_to(np.eye(66), (4, 66, 66)).copy()
    s[:, 3:6, 3:6] = r                                           # qd_world = S qd_body
    assert np.allclose(m_b, np.swapaxes(s, 1, 2) @ m_w @ s, atol=1e-10)
    # the kinetic energy of one motion is the same read either way
    qd_b = qd.copy()
    qd_w = np.einsum("bij,bj->bi", s, qd_b)
    assert np.allclose(np.einsum("bi,bij,bj->b", qd_b, m_b, qd_b), np.einsum("bi,bij,bj->b", qd_w, m_w, qd_w))
    with pytest.raises(ValueError, match="root_angular_velocity must be one of"):
        PriorsPool(character, root_angular_velocity="local")


# ---- the PD error, the temperatures, the ceilings ---------------------------------------------------------
def test_root_pd_error_forms_by_hand():
    q = state.identity_q(1, dtype=torch.float64)
    target = state.with_root_quat(q, torch.tensor([[0.0, 0.0, math.sin(0.15), math.cos(0.15)]], dtype=torch.float64))
    authors = PD_ERRORS["quaternion_vector"](target, q)[0, state.QD_ROOT_ANG]
    rotvec = PD_ERRORS["rotation_vector"](target, q)[0, state.QD_ROOT_ANG]
    assert torch.allclose(authors, torch.tensor([0.0, 0.0, math.sin(0.15)], dtype=torch.float64))  # 0.149
    assert torch.allclose(rotvec, torch.tensor([0.0, 0.0, 0.3], dtype=torch.float64))
    # w >= 0 (pytorch3d's quaternion_multiply standardises): the same rotation given as -quat errs the same way
    flipped = state.with_root_quat(target, -state.root_quat(target))
    assert torch.allclose(PD_ERRORS["quaternion_vector"](flipped, q), PD_ERRORS["quaternion_vector"](target, q))


def test_the_default_loop_uses_the_authors_pd_error_and_exact_inverse():
    dyn = components.dynamics("pd")
    assert dyn.integrator.pd_error is PD_ERRORS["quaternion_vector"]
    assert dyn.priors.eps == 0.0 and dyn.priors.root_angular_velocity == "body"


def test_pd_gain_temperature_and_per_coordinate_ceilings():
    gains = PDGains([25.0, 12.0, 1.6], [1.5, 0.1, 0.05], temperature=0.5, learnable=True, per_coordinate=True)
    assert gains.log_kp_ceiling.shape == (66,) and gains.log_kd_ceiling.shape == (66,)
    raw = torch.ones(1, 132)
    kp, kd = gains(raw)
    sig = torch.sigmoid(torch.tensor(2.0))                      # sigmoid(1 / 0.5)
    assert torch.allclose(kp[0, :3], 25.0 * sig) and torch.allclose(kp[0, 3:6], 12.0 * sig)
    assert torch.allclose(kd[0, 6:], 0.05 * sig)
    kp.sum().backward()
    assert (gains.log_kp_ceiling.grad != 0).all()              # each coordinate's own ceiling learns
    grouped = PDGains([25.0, 12.0, 1.6], [1.5, 0.1, 0.05], temperature=0.5, learnable=True, per_coordinate=False)
    assert grouped.log_kp_ceiling.shape == (3,) and torch.allclose(grouped(raw)[0], kp)


def test_contact_temperature_divides_the_head_logit():
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    hot, cold = (OSDSystem.from_config(compose(["profile=smoke", "filter=none", "dynamics=pd",
                                                f"model.contact_temperature={t}"])).eval() for t in (1.0, 0.1))
    cold.load_state_dict(hot.state_dict())
    obs = state.identity_q(2, 3, dtype=torch.float32)
    obs[..., state.JOINT_ANGLES] += 0.1 * torch.randn(2, 3, 60)
    obs[..., state.ROOT_HEIGHT] += 0.9
    with torch.no_grad():
        a, b = hot.rollout(obs)["contact_logit"], cold.rollout(obs)["contact_logit"]
    assert torch.allclose(b[:, 1], a[:, 1] / 0.1, rtol=1e-5, atol=1e-5)


# ---- the authors' network and gain, the upgrades of old run configs ---------------------------------------
def test_authors_contact_input_by_hand():
    from osdbench.core.features import AUTHORS_CONTACT_INPUT, authors_contact_input

    kp = torch.zeros(1, 26, 3)
    kp[0, 3] = torch.tensor([0.1, 0.2, 0.3])           # the left ankle moved by (0.1, -0.2, 0.3): L1 0.6
    before = kp.clone()
    before[0, 3] = torch.tensor([0.0, 0.4, 0.0])
    q = state.identity_q(1, dtype=torch.float32)
    q[0, state.JOINT_ANGLES] = torch.arange(60.0)
    x = authors_contact_input(kp, before, q, torch.tensor([[0.2, 0.8]]), torch.tensor([[1.0, 2.0, 3.0]]))
    assert x.shape == (1, AUTHORS_CONTACT_INPUT) == (1, 73)
    assert torch.allclose(x[0, 33 + 3], torch.tensor(0.6)) and x[0, 33:44].sum() == x[0, 36]
    assert torch.equal(x[0, 44:68], torch.arange(24.0))  # the legs' 8 joints, as their q[6:30]
    assert torch.equal(x[0, 68:], torch.tensor([0.2, 0.8, 1.0, 2.0, 3.0]))


def test_authors_network_starts_as_theirs():
    from osdbench.method.authors_net import AuthorsOSDNet

    torch.manual_seed(0)
    net = AuthorsOSDNet(349, hidden=64, n_layers=3, head_width=16, feed_mass_matrix=True, inertia_bias=True)
    assert len({id(net.norm)}) == 1 and not hasattr(net, "norm_1")          # one LayerNorm for the trunk
    out = net(torch.randn(4, 349), torch.randn(4, 73), torch.randn(4, 66, 66))
    assert out["raw_gains"].shape == (4, 132) and out["jacobian"].shape == (4, 2, 66, 3)
    assert torch.equal(out["jacobian"][:, :, :3], torch.zeros(4, 2, 3, 3))  # the identity rows are the loop's
    assert out["m_bias"].abs().max() < 1e-3 and torch.allclose(out["m_bias"], out["m_bias"].transpose(1, 2))
    vertical = out["force"][..., 2]
    assert torch.allclose(vertical.mean(), torch.tensor(9.81), atol=2.0)    # about g per foot, untrained
    assert out["force"][..., :2].abs().max() > 0.05                         # and sideways noise, as theirs


def test_authors_gain_is_a_gru_on_its_input():
    from osdbench.filters.kalmannet import KalmanNetGain

    gain = KalmanNetGain("authors", head_width=8, init_diag=0.5, init_weight_std=1e-3, dropout=0.9, feature_dim=30,
                         embedding_dim=12, gru_size=6, reads_mass_matrix=False).eval()
    assert gain.gru.weight_ih.shape == (18, 30)                             # no projection before the GRU
    k, h = gain.gain(torch.randn(2, 30), torch.randn(2, 12), torch.zeros(2, 6), 0)
    assert k.shape == (2, 67, 67) and h.shape == (2, 6)
    assert torch.allclose(torch.diagonal(k, dim1=1, dim2=2), torch.full((2, 67), 0.5), atol=0.05)


def test_a_run_config_written_before_issue_53_keeps_its_meaning():
    from omegaconf import OmegaConf, open_dict

    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.plumbing.run_config_upgrades import UPGRADES

    cfg = compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias"])
    with open_dict(cfg):
        for key, *_ in UPGRADES:
            section, _, leaf = key.rpartition(".")
            del OmegaConf.select(cfg, section)[leaf]
    old = OSDSystem.from_config(cfg)
    assert old.heads == "ours" and old.contact_temperature == 1.0 and old.filter.architecture == "projected"
    dyn = old.dynamics
    assert dyn.integrator.pd_error is PD_ERRORS["rotation_vector"] and dyn.priors.root_angular_velocity == "world"
    assert dyn.gains.log_kp_ceiling.shape == (3,) and dyn.character.urdf_path is None
    assert "heads" not in cfg.model                                           # the caller's config is left as it was
    new = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias"]))
    assert new.heads == "authors" and new.filter.architecture == "authors"


# ---- the loop in the authors' body frame (character.frame) ------------------------------------------------
def test_a_character_in_their_frame_reads_their_numbers(authors_urdf, rng):
    """Their URDF in their frame: Pinocchio's M, h, centre of mass at their 67 numbers are RBDL's (no change of
    coordinates); our proxy built in their frame is our proxy's body (gravity and centre of mass at the pose)."""
    body = FloatingBaseBody(authors_urdf)
    pool = PriorsPool(Character(urdf=authors_urdf, frame="authors"), root_angular_velocity="body")
    q_ours = torch.from_numpy(random_q(rng, 3))
    qt = to_authors(q_ours).numpy()
    qd = rng.normal(size=(3, 66))
    m, h, com, _ = pool.priors(qt, qd, inverse=False)
    for b in range(3):
        assert np.allclose(m[b], body.mass_matrix(qt[b]), atol=1e-10)
        assert np.allclose(h[b], body.nonlinear_effects(qt[b], qd[b]), atol=1e-9)
        assert np.allclose(com[b], body.center_of_mass(qt[b])[0], atol=1e-12)
    ours, theirs = Character(), Character(frame="authors")
    com_o = PriorsPool(ours).priors(q_ours.numpy(), np.zeros((3, 66)), inverse=False)[2]
    com_t = PriorsPool(theirs).priors(qt, np.zeros((3, 66)), inverse=False)[2]
    assert np.allclose(com_o, com_t, atol=1e-12)
    assert np.allclose(keypoint_positions(ours, q_ours.numpy()), keypoint_positions(theirs, qt), atol=1e-12)


def test_the_loop_reads_and_returns_our_convention_in_either_frame():
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    torch.manual_seed(0)
    obs = state.identity_q(2, 4, dtype=torch.float64)
    obs[..., state.ROOT_HEIGHT] += 0.9
    obs[..., state.JOINT_ANGLES] += 0.2 * torch.randn(2, 4, 60, dtype=torch.float64)
    for frame in ("authors", "ours"):
        system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                                f"character.frame={frame}"])).double().eval()
        assert system.authors_frame == (frame == "authors")
        with torch.no_grad():
            ls = system.init_loop(obs[:, 0])
            # the loop's own state is theirs; what it gives back is ours
            assert torch.allclose(state.align_quat_hemisphere(system.loop_pose(ls), obs[:, 0]), obs[:, 0], atol=1e-9)
            if frame == "authors":
                assert torch.allclose(ls.q, to_authors(obs[:, 0]), atol=1e-9)
            out = system.rollout(obs)
        assert out["q"].shape == obs.shape
        assert torch.allclose(state.align_quat_hemisphere(out["q"][:, 0], obs[:, 0]), obs[:, 0], atol=1e-9)
