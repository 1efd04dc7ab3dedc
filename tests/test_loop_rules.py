"""The loop's variants against hand-worked cases: the Kalman update in both innovation forms, the two reset
rules, a missing observation (no update: the filtered state is the prediction), and the state the loop starts
from."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from osdbench.core import features, state
from osdbench.method.loop_rules import (
    AuthorsReset,
    ContinueAfterGap,
    GeodesicInnovation,
    LinearInnovation,
    LoopStart,
    OursReset,
    ProductInnovation,
)


def _pose(pos=(0.0, 0.0, 0.9), yaw=0.0, angles=0.0, batch=1) -> torch.Tensor:
    """(batch, 67) with the root at ``pos``, rotated by ``yaw`` about z, every joint angle ``angles``."""
    q = state.identity_q(batch, dtype=torch.float64)
    q[:, state.ROOT_POS] = torch.tensor(pos, dtype=torch.float64)
    xyzw = torch.tensor(Rotation.from_rotvec([0, 0, yaw]).as_quat(), dtype=torch.float64)
    q = state.with_root_quat(q, xyzw.expand(batch, 4))
    q[:, state.JOINT_ANGLES] = angles
    return q


def _yaw(q: torch.Tensor) -> float:
    return Rotation.from_quat(state.root_quat(q)[0].numpy()).as_rotvec()[2]


FORMS = [ProductInnovation(), LinearInnovation(), GeodesicInnovation()]


@pytest.mark.parametrize("form", FORMS, ids=lambda f: f.name)
def test_update_moves_positions_and_angles_k_of_the_way_toward_the_observation(form):
    q_pred, obs = _pose((0.0, 0.0, 0.9), angles=0.1), _pose((0.2, -0.1, 1.0), angles=0.3)
    k = 0.25 * torch.eye(state.Q_DIM, dtype=torch.float64)[None]
    q = form.update(q_pred, k, form.innovation(obs, q_pred, None))
    # hand-worked: p + k (p_obs - p) = (0.05, -0.025, 0.925); angles 0.1 + 0.25 * 0.2 = 0.15
    assert torch.allclose(q[0, state.ROOT_POS], torch.tensor([0.05, -0.025, 0.925], dtype=torch.float64))
    assert torch.allclose(q[0, state.JOINT_ANGLES], torch.full((60,), 0.15, dtype=torch.float64))


def test_product_update_turns_the_root_k_a_over_2_plus_k():
    """The authors' product form: with K = k I a yaw error a moves the root by k a / (2 + k) (for small a);
    the linear form by about k a (its docstring's claim, worked by hand here)."""
    a, k = 0.02, 0.5
    q_pred, obs = _pose(yaw=0.0), _pose(yaw=a)
    kmat = k * torch.eye(state.Q_DIM, dtype=torch.float64)[None]
    prod = ProductInnovation()
    turned = _yaw(prod.update(q_pred, kmat, prod.innovation(obs, q_pred, None)))
    assert math.isclose(turned, k * a / (2 + k), rel_tol=1e-3)
    lin = LinearInnovation()
    assert math.isclose(_yaw(lin.update(q_pred, kmat, lin.innovation(obs, q_pred, None))), k * a, rel_tol=2e-3)


def test_geodesic_update_turns_the_root_k_a_and_k_one_gives_the_observation():
    """The geodesic form: a rotation error of angle a (any axis, not small) moves by exactly k a; K = I returns
    the observation (its rotation, position and joints), which the product form does not (it turns a / 3)."""
    a, k = 0.7, 0.5
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    q_pred = _pose(yaw=0.4, angles=0.1)
    obs = _pose((0.3, -0.2, 1.0), angles=-0.2)
    r_pred = Rotation.from_quat(state.root_quat(q_pred)[0].numpy())
    r_obs = Rotation.from_rotvec(a * axis) * r_pred
    obs = state.with_root_quat(obs, torch.tensor(r_obs.as_quat(), dtype=torch.float64)[None])
    geo, eye = GeodesicInnovation(), torch.eye(state.Q_DIM, dtype=torch.float64)[None]
    turned = geo.update(q_pred, k * eye, geo.innovation(obs, q_pred, None))
    step = Rotation.from_quat(state.root_quat(turned)[0].numpy()) * r_pred.inv()
    assert np.allclose(step.as_rotvec(), k * a * axis, atol=1e-9)  # scipy's rotation: exactly k a about the axis
    back = geo.update(q_pred, eye, geo.innovation(obs, q_pred, None))
    assert torch.allclose(back[:, :66], obs[:, :66]) and torch.allclose(state.root_quat(back), state.root_quat(obs))
    prod = ProductInnovation()
    assert not torch.allclose(state.root_quat(prod.update(q_pred, eye, prod.innovation(obs, q_pred, None))),
                              state.root_quat(obs), atol=1e-2)


def test_a_zero_gain_or_a_zero_innovation_changes_nothing():
    q_pred, obs = _pose(angles=0.1), _pose((0.3, 0.0, 1.0), yaw=0.4, angles=-0.2)
    for form in FORMS:
        zero_k = torch.zeros(1, state.Q_DIM, state.Q_DIM, dtype=torch.float64)
        assert torch.allclose(form.update(q_pred, zero_k, form.innovation(obs, q_pred, None)), q_pred)
        eye = torch.eye(state.Q_DIM, dtype=torch.float64)[None]
        assert torch.allclose(form.update(q_pred, eye, form.innovation(q_pred, q_pred, None)), q_pred)


def test_authors_reset_replaces_rotation_and_joints_and_zeroes_velocity_past_the_threshold():
    rule = AuthorsReset(threshold=1.6)
    q = _pose(batch=3)                                   # current state: yaw 0
    obs = torch.cat([_pose((1.0, 2.0, 0.9), yaw=2.0, angles=0.5),   # |yaw| 2.0 > 1.6: reset
                     _pose((1.0, 2.0, 0.9), yaw=1.0, angles=0.5),   # 1.0 < 1.6: kept
                     _pose((1.0, 2.0, 0.9), yaw=-2.0, angles=0.5)])  # past it but not observed: kept
    replacement = _pose((9.0, 9.0, 9.0), yaw=0.1, angles=-0.3, batch=3)
    qd = torch.ones(3, state.QD_DIM, dtype=torch.float64)
    observed = torch.tensor([[True], [True], [False]])
    out, qd_out = rule(obs, q, q, replacement, qd, observed)
    # row 0: the replacement's rotation and joints, the observation's position; qd zeroed
    assert torch.allclose(out[0, state.ROOT_POS], obs[0, state.ROOT_POS])
    assert torch.allclose(state.root_quat(out)[0], state.root_quat(replacement)[0])
    assert torch.allclose(out[0, state.JOINT_ANGLES], replacement[0, state.JOINT_ANGLES])
    assert torch.count_nonzero(qd_out[0]) == 0
    # rows 1 and 2 unchanged
    assert torch.equal(out[1:], obs[1:]) and torch.equal(qd_out[1:], qd[1:])


def test_ours_reset_replaces_only_the_root_rotation_and_its_spin():
    rule = OursReset(threshold=1.6)
    q_pred = _pose(yaw=0.0)
    obs = _pose((1.0, 0.0, 0.9), yaw=2.5, angles=0.4)
    replacement = _pose(yaw=0.2, angles=-0.3)
    qd = torch.arange(state.QD_DIM, dtype=torch.float64)[None] + 1.0
    out, qd_out = rule(obs, q_pred, q_pred, replacement, qd, torch.tensor([[True]]))
    assert torch.allclose(state.root_quat(out), state.root_quat(replacement))
    assert torch.equal(out[:, state.JOINT_ANGLES], obs[:, state.JOINT_ANGLES])  # joints kept
    assert torch.count_nonzero(qd_out[:, state.QD_ROOT_ANG]) == 0
    assert torch.equal(qd_out[:, state.QD_ROOT_LIN], qd[:, state.QD_ROOT_LIN])
    assert torch.equal(qd_out[:, state.QD_JOINTS], qd[:, state.QD_JOINTS])
    small = _pose(yaw=1.0)  # below the threshold: nothing changes
    assert torch.equal(rule(small, q_pred, q_pred, replacement, qd, torch.tensor([[True]]))[0], small)


def test_a_missing_observation_gets_no_update():
    """valid = 0: the fused state is the prediction q_{t+1|t}; valid = 1: it moves toward the observation."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=classical_kf", "filter.ratio=1"])).eval()
    rng = np.random.default_rng(0)
    obs0 = _pose(batch=2).float()
    obs1 = obs0.clone()
    obs1[:, state.ROOT_POS] += torch.tensor(rng.normal(0, 0.05, (2, 3)), dtype=torch.float32)
    obs1[:, state.JOINT_ANGLES] += 0.1
    with torch.no_grad():
        ls = system.init_loop(obs0)
        _, out = system.step(ls, obs1, torch.tensor([0.0, 1.0]))
    assert torch.allclose(out["q"][0], out["q_pred"][0])
    assert not torch.allclose(out["q"][1], out["q_pred"][1], atol=1e-4)
    assert torch.all(out["k_diag"][0] == 0) and torch.all(out["k_diag"][1] > 0)


def test_an_observed_root_position_takes_the_observation_on_observed_frames_only():
    """``model.root_position=observed``: the fused root position is the observation's where one came (the
    joints still fused by the gain), the prediction's where none did; ``filtered`` stops short of it (K < 1)."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    obs0 = _pose(batch=2).float()
    obs1 = obs0.clone()
    obs1[:, state.ROOT_POS] += torch.tensor([[0.05, -0.03, 0.02], [0.04, 0.06, -0.01]])
    obs1[:, state.JOINT_ANGLES] += 0.1
    outs = {}
    for rule in ("filtered", "observed"):
        system = OSDSystem.from_config(compose(["profile=smoke", "filter=classical_kf", "filter.ratio=1",
                                                f"model.root_position={rule}"])).eval()
        with torch.no_grad():
            outs[rule] = system.step(system.init_loop(obs0), obs1, torch.tensor([0.0, 1.0]))[1]
    seen, held = outs["observed"], outs["filtered"]
    assert torch.allclose(seen["q"][1, state.ROOT_POS], obs1[1, state.ROOT_POS], atol=1e-6)
    assert not torch.allclose(held["q"][1, state.ROOT_POS], obs1[1, state.ROOT_POS], atol=1e-3)
    assert torch.allclose(seen["q"][1, state.JOINT_ANGLES], held["q"][1, state.JOINT_ANGLES])  # joints: the gain's
    assert torch.allclose(seen["q"][0], seen["q_pred"][0])  # missing: the prediction, root included


@pytest.mark.parametrize("learn", [True, False])
def test_observation_matrices_train_or_stay_at_identity(learn):
    """``model.learn_observation_matrices``: C and H of eq. 3 receive a gradient from a rollout's loss (the
    authors'), or are held at I (no gradient, not trained)."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    cfg = compose(["profile=smoke", "filter=kalmannet", f"model.learn_observation_matrices={str(learn).lower()}"])
    system = OSDSystem.from_config(cfg).train()
    obs = _pose(batch=2).float()[:, None].repeat(1, 4, 1)
    obs[:, 1:, state.JOINT_ANGLES] += 0.05 * torch.arange(1, 4, dtype=torch.float32)[None, :, None]
    system.rollout(obs)["q"].square().sum().backward()
    for m in (system.C, system.H):
        assert m.requires_grad is learn
        assert (m.grad is not None and bool(m.grad.abs().sum() > 0)) is learn
        assert torch.equal(m.detach(), torch.eye(state.Q_DIM))


def test_the_gain_reads_how_long_the_loop_has_gone_without_an_observation():
    """``model.gain_reads_gap``: the loop counts the frames it has predicted since its last observation (valid
    1, 0, 0, 1 -> 0, 1, 2, 0) and the gain reads log(1 + n): the same frame's gain differs after a gap of two
    frames from its value after none; without the option the gain input has no such column."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    torch.manual_seed(0)
    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "model.gain_reads_gap=true"])).eval()
    plain = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet"]))
    assert system.filter.gru.input_size == plain.filter.gru.input_size + features.GAP
    obs = _pose(batch=1).float()
    seen = []
    with torch.no_grad():
        ls = system.init_loop(obs)
        for valid in (0.0, 0.0, 1.0):
            ls, _ = system.step(ls, obs, torch.tensor([valid]))
            seen.append(float(ls.unobserved))
        assert seen == [1.0, 2.0, 0.0]
        after_gap = system.init_loop(obs)
        after_gap.unobserved = torch.tensor([[2.0]])
        k_gap = system.step(after_gap, obs)[1]["k_diag"]
        k_none = system.step(system.init_loop(obs), obs)[1]["k_diag"]
    assert not torch.allclose(k_gap, k_none)


@pytest.mark.parametrize("rule", ["continue", "restart"])
def test_after_a_gap_the_loop_restarts_from_the_observation_or_goes_on(rule):
    """``model.after_gap``: a sequence observed again after a missing frame starts again from that observation,
    exactly as a new sequence would (its classical-KF gain schedule from its first step too), with ``restart``;
    with ``continue`` it goes on from its prediction. A sequence that missed nothing goes on under both."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    cfg = compose(["profile=smoke", "filter=classical_kf", "filter.ratio=1", f"model.after_gap={rule}"])
    system = OSDSystem.from_config(cfg).eval()
    obs = _pose(batch=2).float()
    moved = obs.clone()
    moved[:, state.ROOT_POS] += torch.tensor([0.3, -0.2, 0.05])
    moved[:, state.JOINT_ANGLES] += 0.2
    with torch.no_grad():
        ls = system.init_loop(obs)
        ls, _ = system.step(ls, obs, torch.tensor([1.0, 1.0]))
        ls, _ = system.step(ls, obs, torch.tensor([0.0, 1.0]))         # sequence 0 misses a frame
        _, out = system.step(ls, moved, torch.tensor([1.0, 1.0]))      # and is observed again
        _, fresh = system.step(system.init_loop(moved), moved, torch.tensor([1.0, 1.0]))
    restarted = torch.allclose(out["q"][0], fresh["q"][0], atol=1e-6) and torch.equal(out["k_diag"][0],
                                                                                     fresh["k_diag"][0])
    assert restarted is (rule == "restart")
    assert not torch.allclose(out["q"][1], fresh["q"][1], atol=1e-4)
    assert not torch.equal(out["k_diag"][1], fresh["k_diag"][1])   # its schedule is at its third step


def test_after_a_gap_the_relative_damping_reference_can_leave_out_the_gaps_correction():
    """``model.reference_after_gap: prediction`` (with ``dynamics.control.damping=relative``): on the first
    frame observed again after a gap the damping pulls toward the prediction's velocity, not toward the filtered
    state's, which holds the correction that closes the gap; a sequence that missed nothing is unchanged, and
    the one after the gap ends the frame moving less toward the new observation."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    def rolled(reference):
        torch.manual_seed(0)
        cfg = compose(["profile=smoke", "filter=classical_kf", "filter.ratio=1", "dynamics=pd_mass_scaled",
                       "dynamics.control.damping=relative", f"model.reference_after_gap={reference}"])
        system = OSDSystem.from_config(cfg).eval()
        obs = _pose(batch=2).float()
        moved = obs.clone()
        moved[:, state.ROOT_POS] += torch.tensor([0.3, -0.2, 0.0])
        with torch.no_grad():
            ls = system.init_loop(obs)
            ls, _ = system.step(ls, obs, torch.tensor([1.0, 1.0]))
            ls, _ = system.step(ls, obs, torch.tensor([0.0, 1.0]))        # sequence 0 misses a frame
            before = ls.q.clone()
            ls, _ = system.step(ls, moved, torch.tensor([1.0, 1.0]))      # both see the moved observation
        toward = (moved[:, state.ROOT_POS] - before[:, state.ROOT_POS])[:, :2]
        lin = ls.qd[:, state.QD_ROOT_LIN][:, :2]
        return (lin * toward).sum(-1) / toward.norm(dim=-1), ls.qd  # the root's speed toward it (B,), qd (B, 66)

    speed_target, qd_target = rolled("target")
    speed_pred, qd_pred = rolled("prediction")
    assert torch.allclose(qd_pred[1], qd_target[1])             # no gap: the same step
    assert speed_target[0] > 0.5                                 # the correction became a velocity (m/s)
    assert speed_pred[0] < 0.5 * speed_target[0]                 # left out: only the PD's own pull is left


def test_online_tracking_with_restarts_after_gaps_equals_the_offline_rollout(smoke_windows):
    """``model.after_gap=restart`` frame by frame: missing frames (NaN) given to ``OnlineTracker`` give the
    same poses as the offline rollout of the held observation with its validity mask."""
    from osdbench.data.schema import held_source
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_mass_scaled",
                                            "model.after_gap=restart"])).eval()
    frames = smoke_windows[0, :20].clone()
    valid = torch.ones(20)
    valid[[5, 6, 12]] = 0.0
    given = frames.clone()
    given[valid == 0] = float("nan")
    tracker = OnlineTracker(system)
    online = torch.stack([tracker.step(f) for f in given])
    with torch.no_grad():
        offline = system.rollout(frames[held_source(valid.numpy())][None], valid[None])["q"][0]
    assert torch.allclose(online, offline, atol=1e-5)
    # and the restart happened: the loop that goes on gives other poses after the first gap
    system.after_gap = ContinueAfterGap()
    with torch.no_grad():
        going_on = system.rollout(frames[held_source(valid.numpy())][None], valid[None])["q"][0]
    assert torch.allclose(going_on[:7], offline[:7]) and not torch.allclose(going_on[7:], offline[7:], atol=1e-4)


def test_the_loop_starts_at_the_observation_at_rest_by_default():
    """``initial_state: observation``, ``initial_velocity: zero`` (ours): q_0 is the first observation with its
    quaternion normalised, qd_0 = 0, whatever the second observation is."""
    start = LoopStart("observation", "zero", dt=0.04)
    obs0 = _pose(pos=(0.3, -0.2, 0.9), yaw=0.4, angles=0.1)
    obs0[:, state.ROOT_QUAT_XYZ] *= 2.0  # not unit: the start normalises it
    q0 = start.pose(obs0)
    assert torch.allclose(state.root_quat(q0).norm(dim=-1), torch.ones(1, dtype=torch.float64))
    assert torch.equal(q0[:, state.ROOT_POS], obs0[:, state.ROOT_POS])
    assert torch.equal(start.velocity(q0, obs0, _pose(pos=(1.0, 0.0, 0.9))), torch.zeros(1, state.QD_DIM,
                                                                                         dtype=torch.float64))
    assert not start.needs_second_frame and not list(start.parameters())


def test_the_observed_start_velocity_carries_the_first_observation_to_the_second_in_one_frame():
    """``initial_velocity: observed``: hand-worked: a root moved 5 cm along x and turned 0.1 rad about z, a
    joint angle up 0.02 rad, in dt = 0.04 s -> 1.25 m/s, 2.5 rad/s about z, 0.5 rad/s; integrating it over dt
    gives the second observation back; without a second observation it is at rest."""
    dt = 0.04
    start = LoopStart("observation", "observed", dt=dt)
    obs0, obs1 = _pose(yaw=0.3), _pose(pos=(0.05, 0.0, 0.9), yaw=0.4)
    obs1[:, 10] += 0.02
    qd0 = start.velocity(start.pose(obs0), obs0, obs1)
    expected = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
    expected[0, 0], expected[0, 5], expected[0, 10] = 1.25, 2.5, 0.5
    assert torch.allclose(qd0, expected, atol=1e-9)
    assert torch.allclose(state.integrate(obs0, qd0, dt), obs1, atol=1e-9)
    assert torch.equal(start.velocity(obs0, obs0, None), torch.zeros_like(qd0))
    assert start.needs_second_frame


def test_the_learned_start_is_the_authors_maps_and_trains():
    """``learned`` (the authors'): q_0 = normalise(W (obs_0 + [b, 0])) and qd_0 = A e + c with e the authors'
    pose error of obs_1 against obs_0; set by hand (W = 2 I on the root's x, b = 0.1 on y, A = 3 I, c = 1) the
    start follows the formula, and a loss on it reaches all four parameters."""
    start = LoopStart("learned", "learned", dt=0.04)
    with torch.no_grad():
        start.state_map.copy_(torch.eye(state.Q_DIM))
        start.state_map[0, 0] = 2.0
        start.offset.copy_(torch.tensor([0.0, 0.1, 0.0]))
        start.velocity_map.copy_(3.0 * torch.eye(state.QD_DIM))
        start.velocity_bias.fill_(1.0)
    obs0, obs1 = _pose(pos=(0.2, 0.3, 0.9)).float(), _pose(pos=(0.25, 0.3, 0.9), yaw=0.1).float()
    q0 = start.pose(obs0)
    assert torch.allclose(q0[0, state.ROOT_POS], torch.tensor([0.4, 0.4, 0.9]))
    assert torch.allclose(q0[:, 3:], obs0[:, 3:])
    qd0 = start.velocity(q0, obs0, obs1)
    assert torch.allclose(qd0, 3.0 * state.product_error(obs1, obs0) + 1.0)
    lin, yaw = qd0.detach()[0, 0].item(), qd0.detach()[0, 5].item()  # hand-worked: 3 * 5 cm + 1, 3 sin(0.05) + 1
    assert abs(lin - (3 * 0.05 + 1)) < 1e-6 and abs(yaw - (3 * math.sin(0.05) + 1)) < 1e-6
    (q0.sum() + qd0.sum()).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in start.parameters())


@pytest.mark.parametrize("overrides", [["model.initial_velocity=observed"],
                                       ["model.initial_state=learned", "model.initial_velocity=learned"]],
                         ids=["observed", "learned"])
def test_online_tracking_with_a_starting_velocity_equals_the_offline_rollout(smoke_windows, overrides):
    """A start that reads the second observation: the tracker sets the velocity when frame 1 arrives, so its
    poses equal the offline rollout's; and the start changes them (not the default's poses)."""
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker
    from osdbench.plumbing.config import compose

    torch.manual_seed(0)
    system = OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=pd_inertia_bias",
                                            *overrides])).eval()
    frames = smoke_windows[0, :12].clone()
    tracker = OnlineTracker(system)
    online = torch.stack([tracker.step(f) for f in frames])
    with torch.no_grad():
        offline = system.rollout(frames[None])["q"][0]
        system.start = LoopStart("observation", "zero", system.dt)
        at_rest = system.rollout(frames[None])["q"][0]
    assert torch.allclose(online, offline, atol=1e-5)
    assert not torch.allclose(offline[2:], at_rest[2:], atol=1e-4)
