"""The dynamics' parts against hand-worked cases: contact forces with the double-support compensation, and
the sub-step rules (fixed vs re-evaluated PD error)."""

from __future__ import annotations

import components
import pytest
import torch

from osdbench.core import state
from osdbench.simulators.contacts import ContactModel, foot_weights
from osdbench.simulators.integration import SubstepIntegrator


def _jacobian() -> torch.Tensor:
    """(1, 2, 66, 3): each foot's force acts on the root translation rows only (identity on dofs 0-2)."""
    jac = torch.zeros(1, 2, state.QD_DIM, 3, dtype=torch.float64)
    jac[0, :, 0:3, :] = torch.eye(3, dtype=torch.float64)
    return jac


def test_contact_force_is_the_probability_weighted_sum_of_the_foot_forces():
    model = ContactModel(jacobian="predicted", grf_compensation=0.15, compensate_double_support=False, no_slip=False,
                         ground="none", ground_point="lowest", support="authors", support_floor=0.1)
    force = torch.tensor([[[1.0, 2.0, 10.0], [0.0, -1.0, 20.0]]], dtype=torch.float64)
    rho = torch.tensor([[0.5, 0.25]], dtype=torch.float64)
    lam = model.force(_jacobian(), rho, force)
    # hand-worked: 0.5 [1, 2, 10] + 0.25 [0, -1, 20] = [0.5, 0.75, 10]
    assert torch.allclose(lam[0, :3], torch.tensor([0.5, 0.75, 10.0], dtype=torch.float64))
    assert torch.count_nonzero(lam[0, 3:]) == 0


def test_double_support_removes_c_times_the_summed_probabilities():
    model = ContactModel(jacobian="predicted", grf_compensation=0.15, compensate_double_support=True, no_slip=False,
                         ground="none", ground_point="lowest", support="authors", support_floor=0.1)
    force = torch.tensor([[[0.0, 0.0, 10.0], [0.0, 0.0, 10.0]]], dtype=torch.float64)
    both = torch.tensor([[0.8, 0.9]], dtype=torch.float64)   # both feet down: scaled by 1 - 0.15 (0.8 + 0.9)
    one = torch.tensor([[0.8, 0.3]], dtype=torch.float64)    # one foot: no compensation
    assert torch.isclose(model.force(_jacobian(), both, force)[0, 2], torch.tensor(17.0 * (1 - 0.15 * 1.7),
                                                                                     dtype=torch.float64))
    assert torch.isclose(model.force(_jacobian(), one, force)[0, 2], torch.tensor(11.0, dtype=torch.float64))


@pytest.mark.parametrize(("rho", "shared"), [
    ([0.4, 0.0], [1.0, 0.0]),     # one foot down: it carries the whole load
    ([0.3, 0.3], [0.5, 0.5]),     # both: shared by their probabilities
    ([0.9, 0.3], [0.75, 0.25]),
    ([0.02, 0.03], [0.2, 0.3]),   # neither (sum 0.05 below the floor 0.1): the load fades with the sum
])
def test_shared_support_weights_are_the_probabilities_over_their_sum_floored(rho, shared):
    r = torch.tensor([rho], dtype=torch.float64)
    assert torch.allclose(foot_weights(r, "shared", 0.1), torch.tensor([shared], dtype=torch.float64))
    assert torch.equal(foot_weights(r, "authors", 0.1), r)


def test_shared_support_carries_the_body_weight_whichever_foot_is_down_and_the_authors_form_does_not():
    """Both feet's forces at the head's start (m g each, ``OSDNet``): the vertical ground force over m g is
    rho_l + rho_r in the authors' form (0.45 with one foot told down at 0.4), 1 with ``shared``."""
    force = torch.tensor([[[0.0, 0.0, 9.81 * 70.0]] * 2], dtype=torch.float64)
    rho = torch.tensor([[0.4, 0.05]], dtype=torch.float64)
    lift = {}
    for support in ("authors", "shared"):
        model = ContactModel(jacobian="predicted", grf_compensation=0.15, compensate_double_support=False,
                             no_slip=False, ground="none", ground_point="lowest", support=support,
                             support_floor=0.1)
        lift[support] = float(model.force(_jacobian(), rho, force)[0, 2] / (9.81 * 70.0))
    assert lift["authors"] == pytest.approx(0.45)
    assert lift["shared"] == pytest.approx(1.0)


def test_an_unknown_support_rule_is_refused_with_the_valid_ones():
    with pytest.raises(ValueError, match="authors, shared"):
        ContactModel(jacobian="authors", grf_compensation=0.15, compensate_double_support=False, no_slip=False,
                     ground="none", ground_point="lowest", support="normalised", support_floor=0.1)


def test_authors_jacobian_pushes_the_root_with_the_foot_force_and_keeps_the_other_rows():
    """``jacobian: authors``: the root-translation rows are the identity whatever the head predicts there;
    the root-rotation and joint rows are the head's."""
    model = ContactModel(jacobian="authors", grf_compensation=0.15, compensate_double_support=False, no_slip=False,
                         ground="none", ground_point="lowest", support="authors", support_floor=0.1)
    predicted = torch.randn(1, 2, state.QD_DIM, 3, dtype=torch.float64)
    jac = model.jacobians(None, None, predicted)
    assert torch.equal(jac[0, :, :3], torch.eye(3, dtype=torch.float64).expand(2, 3, 3))
    assert torch.equal(jac[:, :, 3:], predicted[:, :, 3:])
    force = torch.tensor([[[1.0, 2.0, 10.0], [0.0, 0.0, 0.0]]], dtype=torch.float64)
    lam = model.force(jac, torch.tensor([[1.0, 0.0]], dtype=torch.float64), force)
    assert torch.allclose(lam[0, :3], force[0, 0])   # the left foot's force on the root, as a force
    # on the other rows: J_left^T f, the head's rows times the force (hand-worked as a matrix product)
    assert torch.allclose(lam[0, 3:], predicted[0, 0, 3:] @ force[0, 0])


@pytest.mark.parametrize(("jacobian", "turns_the_root"), [("authors", False), ("predicted", True)])
def test_untrained_contact_forces_turn_the_root_only_from_the_rest_pose_start(jacobian, turns_the_root):
    """Untrained, the authors' Jacobian head starts near zero: the feet's forces support the root without a
    torque on it; ``predicted`` starts at the rest pose's Jacobians, whose lever arms turn it."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["filter=none", "dynamics=pd", f"dynamics.contacts.jacobian={jacobian}",
                                            "model.heads=ours"]))  # (the rest-pose start is our Jacobian head's)
    q = state.identity_q(1)
    jac = system.dynamics.contacts.jacobians(system.dynamics.character, q,
                                             system.net.jacobian_head.bias.detach().view(1, 2, state.QD_DIM, 3))
    force = torch.tensor([[[0.0, 0.0, 9.81], [0.0, 0.0, 0.0]]])      # the left foot alone carries the body
    lam = system.dynamics.contacts.force(jac, torch.tensor([[1.0, 0.0]]), force)
    assert torch.isclose(lam[0, 2], torch.tensor(9.81))
    torque = lam[0, state.QD_ROOT_ANG].abs().max()
    assert (torque > 0.5) if turns_the_root else (torque < 1e-6), torque


@pytest.mark.parametrize("rule", ["fixed", "reevaluate"])
def test_one_sub_step_is_one_explicit_euler_step_whatever_the_rule(rule):
    dyn = components.dynamics("pd", "dynamics.control.joint_control=prescribed")
    one = SubstepIntegrator(substeps=1, substep_error=rule, pd_error="quaternion_vector",
                            quat_mode="exp", velocity_limit=50.0)
    q = state.identity_q(1, dtype=torch.float64)
    target = q.clone()
    target[:, state.JOINT_ANGLES] = 0.1
    qd = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
    kp, kd = torch.full_like(qd, 4.0), torch.zeros_like(qd)
    m = torch.eye(state.QD_DIM, dtype=torch.float64)[None]
    h = torch.zeros_like(qd)
    qd_new, qdd, _ = one.velocity_update(dyn.law, q, target, qd, kp, kd, m, h, torch.zeros_like(qd), None, 0.1)
    # prescribed joints follow the PD: qdd = kp * err = 0.4 rad/s^2, qd = 0.04 rad/s after dt = 0.1
    assert torch.allclose(qdd[:, state.QD_JOINTS], torch.full((1, 60), 0.4, dtype=torch.float64))
    assert torch.allclose(qd_new[:, state.QD_JOINTS], torch.full((1, 60), 0.04, dtype=torch.float64))


def test_reevaluated_error_shrinks_as_the_sub_steps_approach_the_target():
    """Two sub-steps: the fixed rule pushes twice with the start error; the re-evaluated rule's second push
    uses the error left after the first half-step, so it ends with a smaller velocity."""
    dyn = components.dynamics("pd", "dynamics.control.joint_control=prescribed")
    q = state.identity_q(1, dtype=torch.float64)
    target = q.clone()
    target[:, state.JOINT_ANGLES] = 0.1
    args = dict(qd=torch.zeros(1, state.QD_DIM, dtype=torch.float64))
    kp = torch.full((1, state.QD_DIM), 400.0, dtype=torch.float64)
    kd = torch.zeros_like(kp)
    m = torch.eye(state.QD_DIM, dtype=torch.float64)[None]
    zero = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
    out = {}
    for rule in ("fixed", "reevaluate"):
        integ = SubstepIntegrator(substeps=2, substep_error=rule, pd_error="quaternion_vector",
                            quat_mode="exp", velocity_limit=50.0)
        out[rule] = integ.velocity_update(dyn.law, q, target, args["qd"], kp, kd, m, zero, zero, None, 0.1)[0]
    # hand-worked (dt/2 = 0.05): fixed qd = 2 * 0.05 * 400 * 0.1 = 4.0; re-evaluated: first push 2.0, pose
    # moves 0.05 * 2.0 = 0.1 (the whole error), second push 0 -> 2.0
    assert torch.allclose(out["fixed"][:, state.QD_JOINTS], torch.full((1, 60), 4.0, dtype=torch.float64))
    assert torch.allclose(out["reevaluate"][:, state.QD_JOINTS], torch.full((1, 60), 2.0, dtype=torch.float64))


@pytest.mark.parametrize("damping, expected_qdd", [("absolute", -2.0), ("relative", 0.0)])
def test_relative_damping_lets_a_body_move_with_its_target(damping, expected_qdd):
    """Hand case: joints at their target and moving with it at 1 rad/s (the target advanced 0.1 rad in dt =
    0.1 s). Absolute damping (the authors') decelerates them by kd qd = 2 rad/s^2, so the body falls behind;
    relative damping pulls toward the target's velocity and leaves them alone."""
    dyn = components.dynamics("pd", "dynamics.control.joint_control=prescribed",
                              f"dynamics.control.damping={damping}", "dynamics.integration.substeps=1")
    target = state.identity_q(1, dtype=torch.float64)
    target_prev = target.clone()
    target_prev[:, state.JOINT_ANGLES] = -0.1
    qd = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
    qd[:, state.QD_JOINTS] = 1.0
    kp, kd = torch.full_like(qd, 4.0), torch.full_like(qd, 2.0)
    m = torch.eye(state.QD_DIM, dtype=torch.float64)[None]
    zero = torch.zeros_like(qd)
    qd_ref = dyn.damping_reference(target, target_prev, 0.1)
    assert (qd_ref is None) == (damping == "absolute")
    if qd_ref is not None:
        assert torch.allclose(qd_ref[:, state.QD_JOINTS], torch.ones(1, 60, dtype=torch.float64))
    _, qdd, _ = dyn.velocity_update(target, target, qd, kp, kd, m, zero, zero, None, 0.1, qd_ref=qd_ref)
    assert torch.allclose(qdd[:, state.QD_JOINTS], torch.full((1, 60), expected_qdd, dtype=torch.float64))


def test_stance_slip_velocity_hand_cases():
    """Left foot down (rho 1) sliding at (0.3, -0.2) m/s while the right swings: the slip is the left foot's
    horizontal velocity; both feet half down, moving at (1, 0) and (0, 1): their average times 0.5; no foot
    down: no slip; the vertical part is never touched."""
    from osdbench.simulators.contacts import stance_slip_velocity

    now = torch.zeros(1, 2, 3, 3)
    nxt = now.clone()
    nxt[:, 0, :, :] = torch.tensor([0.03, -0.02, 0.05])  # dt = 0.1 -> (0.3, -0.2, 0.5) m/s
    nxt[:, 1, :, :] = torch.tensor([0.2, 0.0, 0.1])
    slip = stance_slip_velocity(now, nxt, torch.tensor([[1.0, 0.0]]), 0.1)
    assert torch.allclose(slip, torch.tensor([[0.3, -0.2, 0.0]]), atol=1e-6)
    nxt[:, 0], nxt[:, 1] = torch.tensor([0.1, 0.0, 0.0]), torch.tensor([0.0, 0.1, 0.0])
    slip = stance_slip_velocity(now.flatten(1, 2), nxt.flatten(1, 2), torch.tensor([[0.5, 0.5]]), 0.1)
    assert torch.allclose(slip, torch.tensor([[0.25, 0.25, 0.0]]), atol=1e-6)
    assert torch.equal(stance_slip_velocity(now, nxt, torch.zeros(1, 2), 0.1), torch.zeros(1, 3))


@pytest.mark.parametrize("no_slip", [False, True])
def test_a_planted_foot_stays_put_in_the_prediction_with_no_slip(no_slip):
    """Through the system: a body at rest with the left leg swinging back at 2 rad/s about the hip and the
    left foot in contact. The next prediction integrates the corrected velocity: with ``no_slip`` the left
    foot's points keep their horizontal place (the root moves forward instead); without, the foot slides."""
    from osdbench.core.skeleton import CONTACT_KEYPOINTS
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["filter=none", "dynamics=pd", f"dynamics.contacts.no_slip={no_slip}"]))
    q = system.to_loop(state.identity_q(1).float())  # the loop's own convention (character.frame)
    qd = torch.zeros(1, state.QD_DIM)
    qd[:, 6:9] = 2.0  # the left hip's three angles
    out = system._plant_feet(q, qd, torch.tensor([[1.0, 0.0]]), None)
    left = list(CONTACT_KEYPOINTS[0])
    before = system._loop_fk(q, None)[:, left, :2]
    after = system._loop_fk(system.dynamics.integrator.predict(q, out, system.dt), None)[:, left, :2]
    moved = (after - before).mean(1).norm()
    assert (moved < 1e-4) if no_slip else (moved > 1e-2), float(moved)
    assert torch.equal(out[:, 2:], qd[:, 2:])  # only the root's horizontal velocity changes


def test_stance_height_hand_cases():
    """Left foot's points at heights 3, 5, 4 cm and the right's at 8, 9, 10: left foot down (rho 1, 0) -> 3 cm;
    both down -> the mean of their lowest points, 5.5 cm; the left half down -> half its height (the largest
    probability scales it, as the slip); no foot down -> 0."""
    from osdbench.simulators.contacts import lowest_foot_height, stance_height

    feet = torch.zeros(1, 2, 3, 3)
    feet[0, 0, :, 2] = torch.tensor([0.03, 0.05, 0.04])
    feet[0, 1, :, 2] = torch.tensor([0.08, 0.09, 0.10])
    cases = {(1.0, 0.0): 0.03, (1.0, 1.0): 0.055, (0.5, 0.0): 0.015, (0.0, 0.0): 0.0}
    for rho, height in cases.items():
        assert stance_height(feet.flatten(1, 2), torch.tensor([rho]), "lowest").item() == pytest.approx(height,
                                                                                                      abs=1e-7), rho
    assert lowest_foot_height(feet, "lowest").item() == pytest.approx(0.03)  # whatever the head says
    # each foot's mean point instead (left 4 cm, right 9): the left down -> 4 cm, both -> 6.5; the lower foot 4 cm
    assert stance_height(feet, torch.tensor([(1.0, 0.0)]), "mean").item() == pytest.approx(0.04, abs=1e-7)
    assert stance_height(feet, torch.tensor([(1.0, 1.0)]), "mean").item() == pytest.approx(0.065, abs=1e-7)
    assert lowest_foot_height(feet, "mean").item() == pytest.approx(0.04, abs=1e-7)
    feet[0, 1, 2, 2] = -0.01  # a right foot point through the floor is the lowest
    assert lowest_foot_height(feet.flatten(1, 2), "lowest").item() == pytest.approx(-0.01)
    # ... but by their means (left 4 cm, right (8 + 9 - 1) / 3 = 5.33 cm) the left foot is still the lower
    assert lowest_foot_height(feet.flatten(1, 2), "mean").item() == pytest.approx(0.04, abs=1e-7)


@pytest.mark.parametrize("ground", ["none", "contacts", "lowest_foot"])
def test_the_feet_in_contact_stand_on_the_ground_with_ground(ground):
    """Through the system: a body 7 cm above standing height with its right leg swung up, the contact head
    saying the left foot is down (``lowest_foot``: saying neither is, which it ignores). With ``contacts`` or
    ``lowest_foot`` the estimate's root is lowered until the left foot's lowest point is on z = 0 (the right, in
    the air, stays above it) and nothing but the root's z moves; with ``none`` the estimate is untouched."""
    from osdbench.core.skeleton import CONTACT_KEYPOINTS, JOINT_NAMES
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    # (the rule on the loop's own states, built here in our convention: character.frame=ours)
    system = OSDSystem.from_config(compose(["filter=none", "dynamics=pd", f"dynamics.contacts.ground={ground}",
                                            "character.frame=ours"]))
    q = state.identity_q(1)
    hip = state.JOINT_ANGLES.start + 3 * JOINT_NAMES.index("r_hip")
    q[:, hip : hip + 3] = torch.tensor([0.6, 0.6, 0.0])  # the right leg swung up
    feet = system.fk(q)[:, [i for foot in CONTACT_KEYPOINTS for i in foot], 2]
    q = state.shift_root_height(q, 0.07 - feet[:, :3].amin(1))  # the left foot's lowest point 7 cm up
    logits = torch.tensor([[-30.0, -30.0]] if ground == "lowest_foot" else [[30.0, -30.0]])
    out = system._stand_on_ground(q, {"contact_logit": logits}, None)
    lowest = system.fk(out)[:, list(CONTACT_KEYPOINTS[0]), 2].amin()
    grounded = ground != "none"
    assert lowest.item() == pytest.approx(0.0 if grounded else 0.07, abs=1e-6)
    assert system.fk(out)[:, list(CONTACT_KEYPOINTS[1]), 2].amin() > (1e-3 if grounded else 0.07)
    moved = (out - q).abs()
    assert moved[:, state.ROOT_HEIGHT].item() == pytest.approx(0.07 if grounded else 0.0, abs=1e-6)
    assert moved.sum().item() == pytest.approx(moved[:, state.ROOT_HEIGHT].item(), abs=1e-9)


@pytest.mark.parametrize("ground", ["contacts", "lowest_foot"])
def test_ground_point_mean_stands_the_mean_of_the_foots_points_on_the_ground(ground):
    """Through the system, ``dynamics.contacts.ground_point=mean``: the left foot (down; the right leg swung up)
    ends with the mean of its three points' heights on z = 0, its lowest point below it."""
    from osdbench.core.skeleton import CONTACT_KEYPOINTS, JOINT_NAMES
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["filter=none", "dynamics=pd", f"dynamics.contacts.ground={ground}",
                                            "dynamics.contacts.ground_point=mean", "character.frame=ours"]))
    q = state.identity_q(1)
    hip = state.JOINT_ANGLES.start + 3 * JOINT_NAMES.index("r_hip")
    ankle = state.JOINT_ANGLES.start + 3 * JOINT_NAMES.index("l_ankle")
    q[:, hip : hip + 3] = torch.tensor([0.6, 0.6, 0.0])  # the right leg swung up
    q[:, ankle : ankle + 3] = torch.tensor([0.0, 0.3, 0.0])  # the left foot pitched: its points at different heights
    q = state.shift_root_height(q, torch.tensor([0.05]))
    out = system._stand_on_ground(q, {"contact_logit": torch.tensor([[30.0, -30.0]])}, None)
    left = system.fk(out)[0, list(CONTACT_KEYPOINTS[0]), 2]
    assert left.mean().item() == pytest.approx(0.0, abs=1e-6)
    assert left.amin().item() < -1e-3


def test_the_paper_contact_rule_as_a_logit_hand_cases():
    """The rule (0.10 m, 0.02 m a frame; softness 0.01, 0.005) on each foot's ``foot`` keypoint: 2 cm up and still
    -> the soft minimum of margins 8 and 4 (3.98: down); 20 cm up -> about -10; 2 cm up but moving 5 cm -> about
    -6; the other points of the foot do not count."""
    import math

    from osdbench.core.metrics import FOOT_POINTS
    from osdbench.core.skeleton import FOOT_KEYPOINTS
    from osdbench.simulators.contacts import rule_contact_logit

    rule = (0.10, 0.02, 0.01, 0.005)
    feet = torch.zeros(3, 6, 3, dtype=torch.float64)
    left, right = (FOOT_POINTS.index(k) for k in FOOT_KEYPOINTS)
    feet[:, left, 2] = torch.tensor([0.02, 0.20, 0.02], dtype=torch.float64)
    feet[:, right, 2] = 0.02
    prev = feet.clone()
    prev[2, left, 0] -= 0.05  # the third case's left foot moved 5 cm
    others = [i for i in range(6) if i not in (left, right)]
    feet[:, others, 2] = 0.5  # the heel and toe points far up: ignored
    logit = rule_contact_logit(feet, prev, rule)
    assert logit[0, 0].item() == pytest.approx(-math.log(math.exp(-8) + math.exp(-4)), rel=1e-9)
    assert logit[1, 0].item() == pytest.approx(-10.0, abs=0.01) and logit[2, 0].item() == pytest.approx(-6.0, abs=0.02)
    assert torch.allclose(logit[:, 1], logit[0, 0].expand(3))  # the right foot: 2 cm up and still, each case


@pytest.mark.parametrize("prior", ["none", "paper_rule"])
def test_the_contact_prior_adds_the_rule_to_the_heads_logit(prior):
    """Through the system: with ``paper_rule`` the step's contact logit is the head's plus the rule's on the loop's
    feet now and a frame before; with ``none`` the head's alone."""
    from types import SimpleNamespace

    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose
    from osdbench.simulators.contacts import rule_contact_logit

    system = OSDSystem.from_config(compose([f"model.contact_prior={prior}"]))
    g = torch.Generator().manual_seed(0)
    feet, before = 0.1 * torch.rand(1, 6, 3, generator=g), 0.1 * torch.rand(1, 6, 3, generator=g)
    head = torch.tensor([[0.3, -0.2]])
    out = system._with_contact_prior({"contact_logit": head}, SimpleNamespace(feet=before), SimpleNamespace(feet=feet))
    expect = head + (rule_contact_logit(feet, before, (0.10, 0.02, 0.01, 0.005)) if prior == "paper_rule" else 0.0)
    assert torch.allclose(out["contact_logit"], expect)


@pytest.mark.parametrize("feet", ["loop", "observation"])
def test_the_contact_prior_reads_the_observations_feet_or_the_loops(feet):
    """A body standing still with its feet 2 cm up, observed so, while the loop's estimate floats 30 cm above it:
    the rule on the observation's feet says down (margins 8 and 4: logit ~ +4), on the loop's feet up (~ -22),
    whatever the untrained head adds (at temperature 1: at the authors' 0.1 the untrained head's logit is ten times
    its raw output)."""
    import dataclasses

    from osdbench.core.metrics import FOOT_POINTS
    from osdbench.core.skeleton import FOOT_KEYPOINTS
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["model.contact_prior=paper_rule", f"model.contact_prior_feet={feet}",
                                            "character.frame=ours",  # (states built here in our convention)
                                            "model.contact_temperature=1.0"]))
    system.eval()
    rows = [FOOT_POINTS.index(k) for k in FOOT_KEYPOINTS]
    q = state.identity_q(1, dtype=torch.float32)
    q = state.shift_root_height(q, 0.02 - system._feet(q, None)[0, rows, 2].max())  # the higher foot keypoint at 2 cm
    ls = system.init_loop(q)
    floating = dataclasses.replace(ls, q=state.shift_root_height(ls.q, torch.tensor([0.3])),
                                   feet=ls.feet + torch.tensor([0.0, 0.0, 0.3]))
    with torch.no_grad():
        _, out = system.step(floating, q)
    logit = out["contact_logit"][0]
    if feet == "observation":
        assert (logit > 2.0).all(), logit
    else:
        assert (logit < -15.0).all(), logit


def _random_pose(seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    q = state.identity_q(1, dtype=torch.float64)
    q[:, state.JOINT_ANGLES] = 0.4 * torch.randn(1, 60, generator=g, dtype=torch.float64)
    quat = state.quat_normalize(torch.randn(1, 4, generator=g, dtype=torch.float64))
    return state.with_root_quat(q, quat)


@pytest.mark.parametrize("seed", [0, 1])
def test_com_jacobian_from_the_mass_matrix_is_the_centre_of_mass_derivative(seed):
    """``jacobian: com``: J_com^T = M[:, :3] / m against central differences of Pinocchio's centre of mass
    along each of our tangent directions (the root's linear velocity world-frame, its rotation vector
    world-frame, the joint angles)."""
    import numpy as np

    from osdbench.simulators.character import Character
    from osdbench.simulators.contacts import com_jacobian_transpose
    from osdbench.simulators.rigid_body import PriorsPool, center_of_mass

    char = Character(inertia="authors")
    q = _random_pose(seed)
    m, _ = PriorsPool(char, n_threads=1).mass_and_bias(q.numpy(), np.zeros((1, state.QD_DIM)))
    jt = com_jacobian_transpose(torch.from_numpy(m))[0]  # (66, 3)
    eps = 1e-6
    for i in range(state.QD_DIM):
        step = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
        step[0, i] = eps
        plus = center_of_mass(char, state.integrate(q, step, 1.0).numpy())
        minus = center_of_mass(char, state.integrate(q, -step, 1.0).numpy())
        np.testing.assert_allclose(jt[i].numpy(), (plus - minus)[0] / (2 * eps), atol=1e-6)
    assert torch.allclose(jt[:3], torch.eye(3, dtype=torch.float64))


def test_com_support_cancels_gravity_in_every_row_and_the_pelvis_support_does_not():
    """The body's weight carried by the feet, at rest, no PD: through the centre of mass's Jacobian the
    forward dynamics (M^-1 (lam - h)) gives zero acceleration in every row; pushed at the pelvis (``authors``)
    the limbs accelerate about it (the diagnosis)."""
    import numpy as np

    from osdbench.simulators.character import Character
    from osdbench.simulators.rigid_body import PriorsPool

    char = Character(inertia="authors")
    q = _random_pose(3)
    m, h = (torch.from_numpy(x) for x in PriorsPool(char, n_threads=1).mass_and_bias(
        q.numpy(), np.zeros((1, state.QD_DIM))))
    weight = torch.tensor([[[0.0, 0.0, 9.81 * char.total_mass]] * 2], dtype=torch.float64) / 2  # (1, 2, 3)
    zero_head = torch.zeros(1, 2, state.QD_DIM, 3, dtype=torch.float64)
    qdd = {}
    for jacobian in ("com", "authors"):
        model = ContactModel(jacobian=jacobian, grf_compensation=0.0, compensate_double_support=False, no_slip=False,
                         ground="none", ground_point="lowest", support="authors", support_floor=0.1)
        lam = model.force(model.jacobians(char, q, zero_head, m), torch.ones(1, 2, dtype=torch.float64), weight)
        qdd[jacobian] = torch.linalg.solve(m, (lam - h).unsqueeze(-1))[0, :, 0]
    assert qdd["com"].abs().max() < 1e-8, qdd["com"].abs().max()
    assert qdd["authors"][state.QD_JOINTS].abs().max() > 1.0  # pushed at the pelvis, the limbs fall about it


def test_the_tables_mass_scaled_rows_are_the_named_dynamics_config():
    """configs/dynamics/pd_mass_scaled.yaml and the physics / optimal_state rows that spell it out as overrides
    of pd_inertia_bias build the same dynamics (one source of the values: a drift between them fails here)."""
    from omegaconf import OmegaConf

    from osdbench.plumbing.config import compose

    named = OmegaConf.to_container(compose(["dynamics=pd_mass_scaled"]).dynamics)
    rows = [r for table in ("physics", "optimal_state") for r in compose([f"ablation={table}"]).ablation.rows
            if "M-scaled" in str(r.name)]
    assert len(rows) == 6
    for r in rows:
        dyn = [o for o in r.overrides if str(o).startswith("dynamics")]
        spelled = OmegaConf.to_container(compose(dyn).dynamics)
        assert {**spelled, "name": named["name"]} == named, r.name


@pytest.mark.parametrize("damping", ["absolute", "relative", "relative_root"])
def test_the_fusing_loops_prediction_carries_a_over_1_plus_a_of_a_constant_velocity_or_all_of_it(damping):
    """The fusing step's velocity comes from the PD pulling the prediction toward the filtered state (the
    authors' structure). Hand-worked steady state of x_p = x_f + u dt, x_f' = x_p + K (y' - x_p),
    u' = u + dt (kp (x_f' - x_p) - kd (u - ref)) on a target y moving at V: with absolute damping (ref = 0)
    the prediction's velocity settles at u / V = a / (1 + a), a = kp dt / kd (here 1/6), whatever K; with
    relative damping (ref the filtered state's velocity) at u = V; ``relative_root`` is relative on the root
    and absolute on the joints."""
    dyn = components.dynamics("pd", "dynamics.control.joint_control=prescribed", f"dynamics.control.damping={damping}",
                              "dynamics.integration.substeps=1", "dynamics.integration.substep_error=fixed")
    dt, speed, k = 0.1, 1.0, 0.6
    x_f = state.identity_q(1, dtype=torch.float64)
    u = torch.zeros(1, state.QD_DIM, dtype=torch.float64)
    kp, kd = torch.full_like(u, 4.0), torch.full_like(u, 2.0)
    m = torch.eye(state.QD_DIM, dtype=torch.float64)[None]
    zero = torch.zeros_like(u)
    rest = state.identity_q(1, dtype=torch.float64)
    for t in range(1, 400):  # the root moves along x and every joint angle turns, both at V
        travelled = speed * dt * t
        y = state.compose_q(torch.tensor([[travelled, 0.0, 0.0]], dtype=torch.float64), state.root_quat(rest),
                            torch.full_like(state.joint_angles(rest), travelled))
        x_p = dyn.integrator.predict(x_f, u, dt)
        x_new = state.integrate(x_p, k * state.difference(y, x_p), 1.0, "exp")
        u, _, _ = dyn.velocity_update(x_p, x_new, u, kp, kd, m, zero, zero, None, dt,
                                      qd_ref=dyn.damping_reference(x_new, x_f, dt))
        x_f = x_new
    a = 4.0 * dt / 2.0
    expected_root = a / (1 + a) if damping == "absolute" else 1.0
    expected_joints = 1.0 if damping == "relative" else a / (1 + a)
    root = u[:, state.QD_ROOT_LIN][:, 0] / speed
    assert torch.allclose(root, torch.full_like(root, expected_root), atol=1e-6), root
    carried = u[:, state.QD_JOINTS] / speed
    assert torch.allclose(carried, torch.full_like(carried, expected_joints), atol=1e-6), carried[0, 0]
