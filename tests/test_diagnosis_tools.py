"""The diagnosis tools' own arithmetic (tools/root_diagnosis.py's leg odometry, tools/dropout_gaps.py's gap
ages, tools/contact_diagnosis.py's contact scores, tools/velocity_carry.py's recursion), against hand-built
cases: their figures back claims in docs/results.md."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch

from osdbench.core import state
from osdbench.simulators.kinematics import ForwardKinematics

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tools"))
from contact_diagnosis import contact_scores, stance_scores  # noqa: E402
from dropout_gaps import by_age, observation_age  # noqa: E402
from prediction_error import constant_velocity, constant_velocity_keypoints  # noqa: E402
from root_diagnosis import odometry_steps  # noqa: E402
from shipped_model_eval import against_input  # noqa: E402
from velocity_carry import carried_by_recursion, measured_carry  # noqa: E402

LEFT_HEEL = 3  # CONTACT_KEYPOINTS[0][0]: a point of the left foot


def _walk_over_the_left_foot(t: int = 12) -> torch.Tensor:
    """(1, T, 67): the legs and the root's yaw move, and the root moves so that the left foot's point 3 stays
    where it is in the world (the foot planted, the body travelling over it)."""
    q = state.identity_q(1, t, dtype=torch.float64)
    phase = torch.arange(t, dtype=torch.float64)[:, None]
    q[0, :, state.JOINT_ANGLES] = 0.25 * torch.sin(0.3 * phase + torch.arange(60, dtype=torch.float64)[None] / 7)
    yaw = 0.05 * phase[:, 0]
    quat = torch.stack([torch.zeros(t), torch.zeros(t), torch.sin(yaw / 2), torch.cos(yaw / 2)], -1).double()
    q = state.with_root_quat(q, quat[None])
    foot_rel = ForwardKinematics(learn_bone_lengths=False)(q, (LEFT_HEEL,))[:, :, 0]  # root at the origin
    q[..., state.ROOT_POS] = foot_rel[:, :1] - foot_rel + torch.tensor([0.0, 0.0, 0.9], dtype=torch.float64)
    return q


def test_odometry_moves_the_root_by_the_planted_foot_and_cancels_a_drift_of_the_observed_root():
    truth = _walk_over_the_left_foot()
    t = truth.shape[1]
    drift = torch.zeros_like(truth)
    drift[..., 0] = 0.003 * torch.arange(t, dtype=torch.float64)  # the observed root drifts 3 mm a frame, feet too
    observed = truth + drift
    left_down = torch.tensor([1.0, 0.0]).expand(1, t, 2)
    steps = odometry_steps(observed, left_down, None)
    true_steps = state.root_position(truth)[:, 1:] - state.root_position(truth)[:, :-1]
    assert true_steps.norm(dim=-1).min() > 5e-3  # the body does travel
    assert torch.allclose(steps, true_steps, atol=1e-9)
    # the wrong foot down: the root follows neither the truth nor the observation
    right_down = torch.tensor([0.0, 1.0]).expand(1, t, 2)
    assert not torch.allclose(odometry_steps(observed, right_down, None), true_steps, atol=1e-3)
    # in flight the observation's own step, drift included
    flight = odometry_steps(observed, torch.zeros(1, t, 2), None)
    assert torch.allclose(flight, state.root_position(observed)[:, 1:] - state.root_position(observed)[:, :-1])


def test_observation_age_counts_the_frames_since_the_last_observation():
    valid = np.array([[1, 0, 0, 1, 0], [1, 1, 0, 0, 0]])
    assert observation_age(valid).tolist() == [[0, 1, 2, 0, 1], [0, 0, 1, 2, 3]]


def test_by_age_pools_frames_at_and_above_the_last_age_and_skips_frame_zero():
    err = np.array([[100.0, 1.0, 2.0, 3.0, 4.0]])
    held = np.array([[100.0, 10.0, 20.0, 30.0, 40.0]])
    age = np.array([[0, 0, 1, 2, 3]])
    row = by_age(err, held, age, max_age=2)
    assert row["MPJPE"] == 2.5 and row["held"] == 25.0   # frame 0 scores nothing
    assert row["age 0"] == 1.0 and row["age 1"] == 2.0 and row["age 2+"] == 3.5 and row["held 2+"] == 35.0
    assert row["frames 2+"] == 2


def test_frames_since_gap_counts_the_observed_frames_after_a_gap_only():
    from dropout_gaps import frames_since_gap

    valid = np.array([[1, 1, 0, 0, 1, 1, 1, 0, 1]])
    assert frames_since_gap(valid).tolist() == [[0, 0, 0, 0, 1, 2, 3, 0, 1]]


def test_contact_scores_tell_an_informed_head_from_a_blind_one():
    """Ground truth down on 6 of 10 foot-frames. A head that ranks every contact above every swing: AUC 1; the
    same probabilities reversed: AUC 0; one constant probability: AUC 0.5 (no information). With rho > 0.5 on
    4 of the 6 contacts and on 1 swing: recall 4/6, precision 4/5."""
    contact = np.array([1, 1, 1, 1, 1, 1, 0, 0, 0, 0], dtype=float)
    rho = np.array([0.9, 0.8, 0.7, 0.6, 0.45, 0.44, 0.55, 0.3, 0.2, 0.1])
    s = contact_scores(rho, contact)
    assert s["contact rate"] == 0.6 and abs(s["recall"] - 4 / 6) < 1e-12 and abs(s["precision"] - 0.8) < 1e-12
    assert abs(s["AUC"] - 22 / 24) < 1e-12  # one swing (0.55) above two contacts (0.45, 0.44): 2 of 24 pairs lost
    assert contact_scores(np.array([0.9] * 6 + [0.1] * 4), contact)["AUC"] == 1.0
    assert contact_scores(np.array([0.1] * 6 + [0.9] * 4), contact)["AUC"] == 0.0
    assert contact_scores(np.full(10, 0.48), contact)["AUC"] == 0.5


def test_stance_scores_measure_the_feet_against_the_truth_where_it_is_down():
    """Two contact foot-frames, the output's feet 20 and 10 mm above the truth's (mean of the points) with the
    lowest point at 5 and 0 mm; the head calls only the second down; a swing frame 300 mm up is left out."""
    h = {"contact": np.array([1.0, 1.0, 0.0]), "rho": np.array([0.2, 0.9, 0.9]),
         "mean": np.array([0.030, 0.015, 0.4]), "mean_gt": np.array([0.010, 0.005, 0.1]),
         "lowest": np.array([0.005, 0.0, 0.3]), "lowest_gt": np.array([0.0, -0.002, 0.05])}
    s = stance_scores(h)
    assert abs(s["float"] - 15.0) < 1e-9 and abs(s["float, head down"] - 10.0) < 1e-9
    assert abs(s["lowest"] - 2.5) < 1e-9 and abs(s["lowest, head down"]) < 1e-9
    assert abs(s["truth's lowest"] + 1.0) < 1e-9


def test_the_carry_recursion_settles_at_a_over_1_plus_a_or_at_the_velocity():
    """One sub-step, kp 4, kd 2, dt 0.1: a = 0.2, so absolute damping settles at 1/6 of the velocity whatever
    the gain, relative damping at all of it (the same hand-worked case as tests/test_dynamics_parts.py)."""
    for k in (0.3, 0.9):
        absolute = carried_by_recursion(4.0, 2.0, k, False, 0.1, 1, False, 400)
        relative = carried_by_recursion(4.0, 2.0, k, True, 0.1, 1, False, 400)
        assert abs(absolute[-1] - 1 / 6) < 1e-6 and abs(relative[-1] - 1.0) < 1e-6
        assert absolute[0] == 0.0  # started at rest


def test_measured_carry_is_one_for_a_prediction_that_moves_with_the_truth_and_zero_for_one_that_stands():
    t = 50
    rest = state.identity_q(2, t, dtype=torch.float64)
    along_x = torch.zeros(2, t, 3, dtype=torch.float64)
    along_x[..., 0] = 0.03 * torch.arange(t, dtype=torch.float64)  # the root moves along x
    gt = state.compose_q(along_x, state.root_quat(rest), state.joint_angles(rest))
    q = gt.clone()
    assert np.allclose(measured_carry(q, gt, gt), 1.0)  # the prediction is the true next state
    standing = gt.clone()
    standing[:, 1:] = gt[:, :-1]  # the prediction of frame t is the state of frame t - 1
    assert np.allclose(measured_carry(q, standing, gt), 0.0)


def test_constant_velocity_carries_uniform_motion_exactly_and_misses_an_acceleration_by_its_size():
    """A root moving and yawing at constant rates and joints turning uniformly is extrapolated exactly (frames 2
    on); a joint angle accelerating at a per frame^2 comes out a short, as 2 x_{t-1} - x_{t-2} must; the first
    two frames are copied."""
    t = 8
    n = torch.arange(t, dtype=torch.float64)
    q = state.identity_q(1, t, dtype=torch.float64)
    q[0, :, state.ROOT_POS] = torch.stack([0.1 * n, -0.05 * n, 0.9 + 0 * n], -1)
    q[0, :, state.JOINT_ANGLES] = 0.02 * n[:, None] * torch.arange(1, 61, dtype=torch.float64)[None] / 60
    yaw = 0.2 * n
    q = state.with_root_quat(q, torch.stack([0 * n, 0 * n, torch.sin(yaw / 2), torch.cos(yaw / 2)], -1)[None])
    assert torch.allclose(constant_velocity(q), q, atol=1e-12)
    a = 0.01
    q[0, :, 10] += 0.5 * a * n ** 2
    miss = q[0, 2:, 10] - constant_velocity(q)[0, 2:, 10]
    assert torch.allclose(miss, torch.full_like(miss, a), atol=1e-12)
    kp = np.random.default_rng(0).normal(size=(t, 26, 3))
    kp[2:] = kp[:2].mean(0)  # stands still from frame 2: the extrapolation of frames 0, 1 moves on
    cv = constant_velocity_keypoints(kp)
    assert np.array_equal(cv[:2], kp[:2])
    assert np.allclose(cv[2], 2 * kp[1] - kp[0]) and np.allclose(cv[4:], kp[4:])


def test_against_input_pairs_each_model_with_the_input_of_its_own_clip_and_draw():
    """Hand-worked: two (clip, draw) units of 11 and 21 frames (weights 10, 20); the model is 1 mm below the
    input on the first and 2 mm above on the second: mean (10 * -1 + 20 * 2) / 30 = 1, standard error
    sqrt(10^2 2^2 + 20^2 1^2) / 30. Rows are shuffled, so a pairing by position would fail."""
    import pandas as pd

    rows = [("a", 0, 11, "input", 20.0), ("b", 1, 21, "input", 30.0), ("b", 1, 21, "m", 32.0),
            ("a", 0, 11, "m", 19.0)]
    df = pd.DataFrame([{"noise": "n", "clip": c, "draw": d, "frames": f, "model": m, "mpjpe": v, "mpjpe_g": 2 * v}
                       for c, d, f, m, v in rows])
    out = against_input(df).set_index("model").loc["m"]
    assert out["units"] == 2
    assert np.isclose(out["mpjpe - input"], 1.0) and np.isclose(out["mpjpe_g - input"], 2.0)
    assert np.isclose(out["mpjpe se"], np.sqrt(10 ** 2 * 2 ** 2 + 20 ** 2 * 1 ** 2) / 30)
