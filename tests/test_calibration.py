"""The observation model's systematic components, the calibration's bookkeeping and the validity report,
against hand-worked cases."""

import numpy as np
import pandas as pd
import pytest
import torch

from osdbench.core import state
from osdbench.core.skeleton import CONTACT_KEYPOINTS, Skeleton
from osdbench.data import observation as obs
from osdbench.data.synthetic import generate_clip, subject_scales
from osdbench.jobs.calibration import TARGETS, objective_value, split_pose_error, systematic_share
from osdbench.simulators.kinematics import forward_kinematics

FOOT = [k for f in CONTACT_KEYPOINTS for k in f]
#: every random error off, every systematic one off: the observation is the ground truth
QUIET = {"camera_distance": [4.0, 4.0], "camera_height": [1.2, 1.2], "jitter": 0.0, "root_jitter": 0.0,
         "depth_drift": 0.0, "depth_drift_timescale": 1.5, "lateral_drift": 0.0, "pose_bias": 0.0,
         "pose_bias_timescale": 2.0, "burst_rate": 0.0, "burst_frames": 10, "burst_magnitude": 0.0,
         "float_height": 0.0, "root_rot_noise": 0.0, "root_flip_rate": 0.0, "root_flip_frames": 6,
         **obs.SYSTEMATIC_DEFAULTS}


@pytest.fixture(scope="module")
def squat():
    q, kp, contacts, sk = generate_clip("squat", np.random.default_rng(3), 1.0, seconds=3.0)
    return q, kp


def _angles(q):
    return q[:, state.JOINT_ANGLES].reshape(len(q), 20, 3)


def test_quiet_model_returns_the_ground_truth(squat):
    q, kp = squat
    q_hat, _ = obs.observe(q, np.random.default_rng(0), 50.0, QUIET, keypoints=kp)
    np.testing.assert_allclose(q_hat, q, atol=1e-9)


def test_mean_pose_shrinkage_is_linear_toward_the_mean_pose(squat):
    q, kp = squat
    q_hat, _ = obs.observe(q, np.random.default_rng(0), 50.0, {**QUIET, "mean_pose_shrinkage": 0.25})
    expected = _angles(q) + 0.25 * (obs.mean_pose() - _angles(q))  # hand-worked: a quarter of the way there
    np.testing.assert_allclose(_angles(q_hat), expected, atol=1e-9)


def test_definition_offset_is_one_constant_for_every_sequence(squat):
    q, kp = squat
    cfg = {**QUIET, "definition_offset": 0.05, "definition_seed": 11}
    a, _ = obs.observe(q, np.random.default_rng(0), 50.0, cfg)
    b, _ = obs.observe(q[::-1].copy(), np.random.default_rng(99), 50.0, cfg)
    da, db = _angles(a) - _angles(q), _angles(b) - _angles(q[::-1])
    np.testing.assert_allclose(da, da[:1].repeat(len(da), 0), atol=1e-12)  # constant in time
    np.testing.assert_allclose(da[0], db[0], atol=1e-12)  # the same for another sequence and generator
    assert 0.03 < np.sqrt(np.mean(da[0] ** 2)) < 0.07  # RMS about the configured 0.05 (one draw of 60)


def test_motion_lag_is_the_first_order_recursion_and_causal():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(40, 2, 3))
    tau = 3.0
    a = 1 - np.exp(-1 / tau)
    y = np.empty_like(x)
    y[0] = x[0]
    for t in range(1, len(x)):  # hand-worked recursion (a test may loop)
        y[t] = y[t - 1] + a * (x[t] - y[t - 1])
    np.testing.assert_allclose(obs.causal_lag(x, tau), y, atol=1e-12)
    x2 = x.copy()
    x2[25:] += 5.0
    np.testing.assert_allclose(obs.causal_lag(x2, tau)[:25], y[:25], atol=1e-12)  # no look-ahead


def test_depth_scale_gain_places_a_tall_subject_closer(squat):
    q, kp = squat
    scale = 1.08
    q_hat, cam = obs.observe(q, np.random.default_rng(0), 50.0, {**QUIET, "depth_scale_gain": 1.0},
                             bone_scale=scale)
    c = np.asarray(cam["camera_position"])
    d_true = np.linalg.norm(q[:, state.ROOT_POS] - c, axis=1)
    d_obs = np.linalg.norm(q_hat[:, state.ROOT_POS] - c, axis=1)
    np.testing.assert_allclose(d_obs, d_true / scale, rtol=1e-9)  # hand-worked: d / s, on the same ray


def test_full_ground_snap_puts_the_lowest_foot_point_where_the_ground_truth_has_it():
    q, kp, _, sk = generate_clip("walk", np.random.default_rng(5), 1.06, seconds=3.0)  # a taller subject
    cfg = {**QUIET, "ground_snap": 1.0, "ground_snap_timescale": 0.0, "pose_bias": 0.08}
    q_hat, _ = obs.observe(q, np.random.default_rng(0), 50.0, cfg, keypoints=kp)
    average = torch.from_numpy(Skeleton.scaled(1.0).offsets)
    low_obs = forward_kinematics(torch.from_numpy(q_hat), average).numpy()[:, FOOT, 2].min(-1)
    np.testing.assert_allclose(low_obs, kp[:, FOOT, 2].min(-1), atol=1e-9)
    unsnapped, _ = obs.observe(q, np.random.default_rng(0), 50.0, {**cfg, "ground_snap": 0.0}, keypoints=kp)
    low_raw = forward_kinematics(torch.from_numpy(unsnapped), average).numpy()[:, FOOT, 2].min(-1)
    assert np.abs(low_raw - kp[:, FOOT, 2].min(-1)).mean() > 0.01  # without it the feet are off by cm


def test_occlusion_picks_the_limb_turned_away_from_the_camera():
    ident = np.array([0.0, 0.0, 0.0, 1.0])  # body +x (its right) along world +x
    rng = np.random.default_rng(0)
    right_cam = {obs._occluded_chain(ident, np.zeros(3), np.array([5.0, 0, 1]), rng) for _ in range(20)}
    left_cam = {obs._occluded_chain(ident, np.zeros(3), np.array([-5.0, 0, 1]), rng) for _ in range(20)}
    assert right_cam == {"l_leg", "l_arm"} and left_cam == {"r_leg", "r_arm"}


def test_subject_scales_are_stratified_and_the_test_split_spans_the_spread():
    from scipy.stats import norm

    s = subject_scales(8, 0.04, test_subjects=[6, 7], rng=np.random.default_rng(3))
    np.testing.assert_allclose(s[[6, 7]], 1 + 0.04 * norm.ppf([0.25, 0.75]), atol=1e-12)  # -0.67, +0.67 SD
    z6 = norm.ppf((np.arange(6) + 0.5) / 6)  # hand-worked: the training subjects' 6 quantiles
    np.testing.assert_allclose(np.sort(s[:6]), 1 + 0.04 * z6, atol=1e-12)
    big = subject_scales(4000, 0.04)
    assert abs(big.mean() - 1.0) < 1e-9 and abs(big.std() - 0.04) < 0.001


def test_pose_error_split_keeps_the_total_and_inverts():
    for share in (0.0, 0.3, 0.8, 1.0):
        parts = split_pose_error(0.1, share)
        assert np.hypot(parts["definition_offset"], parts["pose_bias"]) == pytest.approx(0.1)
        assert systematic_share(parts) == pytest.approx(share)


def test_objective_is_zero_at_the_paper_row_and_weighs_relative_errors():
    at = {k: v for k, (v, _w) in TARGETS.items()}
    assert objective_value(at) == 0.0
    off = dict(at, mpjpe=at["mpjpe"] * 1.1)
    assert objective_value(off) == pytest.approx(0.01)  # (10 %)^2 x weight 1


def _table(tmp_path, stem, rows):
    cols = {}
    for name, vals in rows:
        for m, (mean, sd, paper) in vals.items():
            cols.setdefault("row", [])
            cols.setdefault(f"{m}_mean", []).append(mean)
            cols.setdefault(f"{m}_std", []).append(sd)
            cols.setdefault(f"paper_{m}", []).append(paper)
        cols["row"].append(name)
    pd.DataFrame(cols).assign(seeds="0 1 2").to_csv(tmp_path / f"{stem}.csv", index=False)


def test_validity_relative_values_ranks_and_resolution(tmp_path):
    from osdbench.jobs import validity

    _table(tmp_path, "optimal_state", [("TRACE", {"mpjpe": (80.0, 0.0, 78.4)}),
                                       ("A", {"mpjpe": (60.0, 0.5, 58.8)}),
                                       ("B", {"mpjpe": (60.5, 0.5, 70.0)})])
    _table(tmp_path, "ckf_ratios", [("TRACE", {"mpjpe": (80.0, 0.0, 78.4)}),
                                    ("cKF_1/1", {"mpjpe": (64.0, 0.1, 59.9)})])
    _table(tmp_path, "physics_metrics", [("TRACE", {"gd": (20.0, 0.0, 12.5)}),
                                         ("OSDCap", {"gd": (10.0, 0.2, 8.2)})])
    rel = validity.relative_table(tmp_path)
    a = rel[(rel.row == "A") & (rel.metric == "mpjpe")].iloc[0]
    assert a.ours_rel == pytest.approx(0.75) and a.paper_rel == pytest.approx(0.75) and a["diff"] == pytest.approx(0)
    assert a.unresolved  # 0.5 mm from B, within 2 sqrt(0.5^2 + 0.5^2) = 1.41 mm
    ckf = rel[rel.row == "cKF_1/1"].iloc[0]
    assert ckf.role == "target" and not ckf.unresolved and ckf.ours_rel == pytest.approx(0.8)
    ranks = validity.rank_agreement(rel).set_index("metric")
    # ours: TRACE 1, A .75, B .756, cKF .8 -> ranks 4,1,2,3; paper: 1, .75, .893, .764 -> 4,1,3,2
    assert ranks.loc["mpjpe", "spearman"] == pytest.approx(1 - 6 * 2 / (4 * 15))
    checks = {c["target"]: c["ok"] for c in validity.targets(rel, validity.rank_agreement(rel), tmp_path, "")}
    assert checks["|ours/TRACE - paper/TRACE| <= 0.05: A mpjpe"]
    assert not checks["|ours/TRACE - paper/TRACE| <= 0.05: B mpjpe"]
    assert checks["Table 5: OSDCap lowers gd relative to TRACE"]


def test_validity_leaves_out_our_rows_that_the_paper_does_not_report(tmp_path):
    """A row of ours with no paper figure (NaN) is not compared, ranked or counted against the paper's rows'
    resolution: with it, A would be 'unresolved' and the Spearman NaN."""
    from osdbench.jobs import validity

    nan = float("nan")
    _table(tmp_path, "optimal_state", [("TRACE", {"mpjpe": (80.0, 0.0, 78.4)}),
                                       ("A", {"mpjpe": (60.0, 0.5, 58.8)}),
                                       ("ours only", {"mpjpe": (60.2, 0.5, nan)})])
    _table(tmp_path, "ckf_ratios", [("TRACE", {"mpjpe": (80.0, 0.0, 78.4)}),
                                    ("cKF_1/1", {"mpjpe": (64.0, 0.1, 59.9)})])
    _table(tmp_path, "physics_metrics", [("TRACE", {"gd": (20.0, 0.0, 12.5)}),
                                         ("OSDCap", {"gd": (10.0, 0.2, 8.2)})])
    rel = validity.relative_table(tmp_path)
    assert "ours only" not in set(rel.row)
    assert not rel[rel.row == "A"].iloc[0].unresolved
    assert np.isfinite(validity.rank_agreement(rel).set_index("metric").loc["mpjpe", "spearman"])


def test_validity_names_the_missing_table(tmp_path):
    from osdbench.jobs import validity

    with pytest.raises(FileNotFoundError, match="optimal_state.csv"):
        validity.relative_table(tmp_path)


def test_depth_ambiguous_error_moves_bones_along_the_camera_ray_only(squat):
    q, kp = squat
    cam = np.array([4.0, 0.5, 1.2])
    average = torch.from_numpy(Skeleton.scaled(1.0).offsets)
    delta = np.zeros((len(q), 20))
    delta[:, 1] = 0.02  # the left knee: the shank swings by 0.02 rad
    dang = obs.depth_ambiguous_angles(q, cam, delta, average)
    q2 = q.copy()
    q2[:, state.JOINT_ANGLES] += dang.reshape(len(q), -1)
    p0 = forward_kinematics(torch.from_numpy(q), average).numpy()
    p1 = forward_kinematics(torch.from_numpy(q2), average).numpy()
    ankle, knee = 3, 2  # keypoints
    move = p1[:, ankle] - p0[:, ankle]
    shank = np.linalg.norm(p0[:, ankle] - p0[:, knee], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(move, axis=-1), 0.02 * shank, rtol=0.02)  # an arc of 0.02 rad
    ray = p0[:, knee] - cam
    bone = p0[:, ankle] - p0[:, knee]
    # the displacement lies in the plane of the bone and the ray (its image is unchanged to first order)
    normal = np.cross(bone, ray)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    assert np.abs(np.einsum("ti,ti->t", move, normal)).max() < 0.02 * 0.02 * shank.max()
    np.testing.assert_allclose(p1[:, :2], p0[:, :2], atol=1e-12)  # nothing above the knee moved


def test_foot_snap_plants_grounded_feet_and_leaves_airborne_ones():
    q, kp, contacts, sk = generate_clip("walk", np.random.default_rng(2), 1.0, seconds=3.0)
    cfg = {**QUIET, "pose_bias": 0.08}
    noisy, _ = obs.observe(q, np.random.default_rng(0), 50.0, cfg, keypoints=kp)
    planted, _ = obs.observe(q, np.random.default_rng(0), 50.0, {**cfg, "foot_snap": 1.0}, keypoints=kp)
    average = torch.from_numpy(Skeleton.scaled(1.0).offsets)
    for foot in (0, 1):
        pts = list(CONTACT_KEYPOINTS[foot])
        gt = kp[:, pts, 2].min(-1)
        before = forward_kinematics(torch.from_numpy(noisy), average).numpy()[:, pts, 2].min(-1) - gt
        after = forward_kinematics(torch.from_numpy(planted), average).numpy()[:, pts, 2].min(-1) - gt
        down = gt < 0.05
        assert np.abs(after[down]).mean() < 0.1 * np.abs(before[down]).mean()  # grounded feet planted
        high = gt > 0.15
        if high.any():
            np.testing.assert_allclose(after[high], before[high], atol=1e-3)  # a foot in the air is left alone
    moved = np.abs(planted - noisy)
    assert moved[:, :6].max() == 0 and moved[:, 6 + 3 * 8:66].max() == 0  # only the legs' angles change


def test_dropout_mask_rate_bursts_and_held_observation(squat):
    q, kp = squat
    rng = np.random.default_rng(4)
    valid = obs.dropout_mask(rng, 2000, 25.0, 0.25, 5)
    assert valid[0] == 1 and abs((1 - valid[1:]).mean() - 0.25) < 0.01
    edges = np.diff(np.r_[0, (valid == 0).astype(int), 0])
    gaps = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)  # lengths of the runs of missing frames
    assert 3 < gaps.mean() < 12  # bursts, not scattered frames
    cfg = {**QUIET, "jitter": 0.01, "dropout_rate": 0.3, "dropout_burst": 4}
    q_hat, meta = obs.observe(q, np.random.default_rng(0), 50.0, cfg)
    v = meta["valid"]
    for t in np.flatnonzero(v == 0):  # a missing frame shows the last observed frame's observation
        last = np.flatnonzero(v[:t] == 1)[-1]
        np.testing.assert_array_equal(q_hat[t], q_hat[last])
    clean, meta0 = obs.observe(q, np.random.default_rng(0), 50.0, {**cfg, "dropout_rate": 0.0})
    assert "valid" not in meta0
    np.testing.assert_array_equal(q_hat[v == 1], clean[v == 1])  # dropout draws after everything else


def test_curve_plot_and_cost_column_render_from_a_csv(tmp_path):
    from osdbench.jobs import report
    from osdbench.plumbing.config import compose

    cfg = compose(["ablation=dropout", f"reports_dir={tmp_path}"])
    rows = [str(r.name) for r in cfg.ablation.rows]
    df = pd.DataFrame({"row": rows, "n_params": 0, "online": True, "cost_us_per_frame": 12.5, "seeds": "0 1",
                       "dataset": "synthetic", "profile": "default", "git_commit": "abc"})
    for m in cfg.ablation.metrics:
        df[f"{m}_mean"], df[f"{m}_std"], df[f"paper_{m}"] = np.arange(len(rows), dtype=float), 0.1, np.nan
    path = tmp_path / "dropout.csv"
    df.to_csv(path, index=False)
    written = report.render(cfg, path)
    assert (tmp_path / "dropout.png").stat().st_size > 1000 and tmp_path / "dropout.png" in written
    assert "cost [µs/frame]" not in (tmp_path / "dropout.md").read_text()  # only where the ablation asks
    md = report.to_markdown(df, "t", cost=True)
    assert "| online | cost [µs/frame] |" in md and "| yes | 12.5 |" in md
    mixed = df.assign(row=["OSDCap | synthetic -> real"] + rows[1:], dataset=["cmu"] + ["synthetic"] * (len(rows) - 1))
    md = report.to_markdown(mixed, "t")
    first = next(line for line in md.splitlines() if line.startswith("| OSDCap"))
    header = next(line for line in md.splitlines() if line.startswith("| row"))
    assert first.replace("\\|", "").count("|") == header.count("|")  # the name's pipe stays inside its cell
    assert "evaluated on `cmu` / `synthetic`" in md


@pytest.mark.parametrize("skeleton", ["subject", "average"])
def test_cmu_calibration_set_is_training_subjects_scored_on_the_scored_bones(skeleton):
    """The cmu calibration set holds training subjects only; a quiet observation scores zero on the clips' own
    bones and the rigs' bone differences (tens of mm) on the average proxy's."""
    from osdbench.jobs import calibration
    from osdbench.plumbing.config import compose

    cfg = compose(["dataset=cmu", "dataset.calibration_every=12", f"model.skeleton={skeleton}"])
    clips = calibration.calibration_clips(cfg)
    held = {str(s) for s in list(cfg.dataset.test_subjects) + list(cfg.dataset.val_subjects)}
    assert clips and not {s.meta["subject"] for s, _scale, _seed in clips} & held
    m = calibration.score_observation(cfg, clips, QUIET)
    if skeleton == "subject":
        assert m["mpjpe"] < 0.01 and m["mpjpe_g"] < 0.01
    else:
        assert m["mpjpe"] > 20.0


def test_ground_snap_on_the_scored_bones():
    """With ``scored_bones`` (the subject's own), the feet are snapped where those bones put them: exact on
    them, off by the leg-length difference on the average bones."""
    q, kp, _, sk = generate_clip("walk", np.random.default_rng(5), 1.06, seconds=3.0)
    cfg = {**QUIET, "ground_snap": 1.0, "ground_snap_timescale": 0.0, "pose_bias": 0.08}
    bones = Skeleton.scaled(1.06).offsets
    q_hat, _ = obs.observe(q, np.random.default_rng(0), 50.0, cfg, keypoints=kp, scored_bones=bones)
    low = forward_kinematics(torch.from_numpy(q_hat), torch.from_numpy(bones)).numpy()[:, FOOT, 2].min(-1)
    np.testing.assert_allclose(low, kp[:, FOOT, 2].min(-1), atol=1e-9)
    average = torch.from_numpy(Skeleton.scaled(1.0).offsets)
    low_avg = forward_kinematics(torch.from_numpy(q_hat), average).numpy()[:, FOOT, 2].min(-1)
    assert np.abs(low_avg - kp[:, FOOT, 2].min(-1)).mean() > 0.01


def test_stage_two_overrides_reproduce_the_observation_config():
    """The learned stage trains under the fitted observation through command-line overrides: they compose back
    to the same config (``randomize: null`` included: written as 'None' it was refused and stage 2 never ran)."""
    from omegaconf import OmegaConf

    from osdbench.jobs.calibration import observation_overrides
    from osdbench.plumbing.config import compose

    base = OmegaConf.to_container(compose([]).observation, resolve=True)
    changed = {**base, "jitter": 0.0123, "depth_drift": 0.0456}
    got = OmegaConf.to_container(compose(observation_overrides(changed)).observation, resolve=True)
    assert got == changed and got["randomize"] is None


def test_bar_plots_number_long_row_names_and_key_them_in_order(tmp_path):
    """Row names longer than ``MAX_TICK_LABEL`` would be cut off under the bars: the ticks become 1 ... N and a
    key gives each number its row, in the table's order; short names stay as they are, with no key."""
    from osdbench.jobs import report

    short = ["TRACE", "OSDCap"]
    assert report.tick_labels(short) == (short, None)
    long = ["TRACE (held) 50%", "OSDCap, M-scaled PD, relative damping on the root, reference after a gap 50%"]
    ticks, key = report.tick_labels(long)
    assert ticks == ["1", "2"] and key.splitlines() == [f"1: {long[0]}", f"2: {long[1]}"]
    df = pd.DataFrame({"row": long, "mpjpe_mean": [1.0, 2.0], "mpjpe_std": 0.1, "paper_mpjpe": np.nan})
    assert report.bar_plot(df, "t", tmp_path / "b.png").stat().st_size > 1000
