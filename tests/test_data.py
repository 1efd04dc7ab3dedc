"""Data schema validation, determinism, contact rule, synthetic physical sanity, windowing."""

import numpy as np
import pytest
import torch

from osdbench.core import state
from osdbench.core.skeleton import CONTACT_KEYPOINTS, JOINT_LIMITS, JOINT_NAMES
from osdbench.data.contacts import contact_labels, foot_height_offset, ground_height
from osdbench.data.schema import DataError, Sequence, load_sequences, save_sequences, validate_sequence
from osdbench.data.synthetic import FAMILIES, generate_clip
from osdbench.data.windows import make_windows, resample


def _seq(t=20):
    q = state.identity_q(t, dtype=torch.float64).numpy()
    return Sequence(q, np.zeros((t, 26, 3)), q.copy(), np.zeros((t, 2)), 25.0, {"name": "x"})


def test_valid_sequence_roundtrip(tmp_path):
    path = save_sequences(tmp_path / "d.npz", [_seq(), _seq(30)])
    seqs = load_sequences(path)
    assert [s.n_frames for s in seqs] == [20, 30] and seqs[0].meta["name"] == "x"


@pytest.mark.parametrize("field,mutate,message", [
    ("observation", lambda s: s.observation.__setitem__((3, 10), np.nan), "non-finite value"),
    ("keypoints", lambda s: setattr(s, "keypoints", np.zeros((20, 17, 3))), r"expected shape \('T', 26, 3\)"),
    ("q", lambda s: s.q.__setitem__((5, 66), 0.5), "not unit length at frame 5"),
    ("fps", lambda s: setattr(s, "fps", 0.0), "positive number"),
    ("contacts", lambda s: s.contacts.__setitem__((0, 0), 0.5), "binary"),
])
def test_schema_errors_name_file_and_field(tmp_path, field, mutate, message):
    s = _seq()
    mutate(s)
    with pytest.raises(DataError, match=message) as e:
        validate_sequence(s, "clip.npz")
    assert str(e.value).startswith(f"clip.npz: field '{field}'")


def test_bad_file_errors(tmp_path):
    with pytest.raises(DataError, match="file not found"):
        load_sequences(tmp_path / "missing.npz")
    np.savez(tmp_path / "partial.npz", q=np.zeros((3, 67)))
    with pytest.raises(DataError, match="field 'keypoints': missing"):
        load_sequences(tmp_path / "partial.npz")


def test_synthetic_is_deterministic():
    a = generate_clip("walk", np.random.default_rng(7), 1.03, 3.0)
    b = generate_clip("walk", np.random.default_rng(7), 1.03, 3.0)
    for x, y in zip(a[:3], b[:3]):
        assert np.array_equal(x, y)
    c = generate_clip("walk", np.random.default_rng(8), 1.03, 3.0)
    assert not np.array_equal(a[0], c[0])


def test_synthetic_dataset_build_is_deterministic(tmp_path):
    from osdbench.data.datasets import load_dataset
    from osdbench.plumbing.config import compose

    cfg = compose(["profile=smoke", f"cache_dir={tmp_path / 'a'}"])
    a = load_dataset(cfg)
    cfg2 = compose(["profile=smoke", f"cache_dir={tmp_path / 'b'}"])
    b = load_dataset(cfg2)
    assert len(a) == len(b) == 3 * 6
    assert all(np.array_equal(x.observation, y.observation) and np.array_equal(x.q, y.q) for x, y in zip(a, b))
    assert {s.meta["action"] for s in a} == set(FAMILIES)
    assert {s.meta["split"] for s in a} == {"train", "test"}


@pytest.mark.parametrize("family", FAMILIES)
def test_synthetic_feet_on_ground_and_not_sliding(family):
    for seed in range(4):
        q, kp, contacts, _ = generate_clip(family, np.random.default_rng(seed), 0.95 + 0.05 * seed, 6.0)
        for f, pts in enumerate(CONTACT_KEYPOINTS):
            on = contacts[:, f].astype(bool)
            feet = kp[:, list(pts)]
            assert np.abs(feet[on, :, 2]).max() <= 0.01  # |z| <= 1 cm at contact frames
            both = on[1:] & on[:-1]
            step = np.linalg.norm(feet[2::2] - feet[:-2:2], axis=-1)  # per 25 Hz frame
            both25 = both[1::2][: len(step)] & both[:-1:2][: len(step)]
            if both25.any():
                assert step[both25].max() <= 0.02
        assert kp[..., 2].min() > -0.01  # nothing below the ground


@pytest.mark.parametrize("family", FAMILIES)
def test_synthetic_joints_within_human_ranges_and_legs_apart(family):
    for seed in range(4):
        q, kp, _, _ = generate_clip(family, np.random.default_rng(seed), 0.92 + 0.05 * seed, 6.0)
        ang = q[:, state.JOINT_ANGLES].reshape(-1, 20, 3)
        for j, name in enumerate(JOINT_NAMES):
            for a in range(3):
                lo, hi = JOINT_LIMITS[name][a]
                assert lo <= ang[:, j, a].min() and ang[:, j, a].max() <= hi, (family, seed, name, "zxy"[a])
        # no self-penetrating legs: knees and ankles of the two legs stay apart
        for left, right in ((2, 7), (3, 8), (4, 9)):
            assert np.linalg.norm(kp[:, left] - kp[:, right], axis=-1).min() > 0.12


def test_contact_rule_hand_cases():
    kp = np.zeros((8, 26, 3))
    kp[:, 4, 2] = [0.05, 0.05, 0.05, 0.15, 0.15, 0.02, 0.02, 0.02]  # left foot height
    kp[:, 4, 0] = [0.0, 0.0, 0.03, 0.03, 0.03, 0.03, 0.03, 0.045]  # slides 3 cm at frame 2, 1.5 cm at 7
    kp[:, 9, 2] = 0.2  # right foot in the air
    c = contact_labels(kp)
    # low & still; slid 3 cm; above 10 cm (x2); came down 13 cm; still; moved 1.5 cm (< 2 cm)
    assert c[:, 0].tolist() == [1, 1, 0, 0, 0, 0, 1, 1]
    assert c[:, 1].tolist() == [0] * 8
    kp[:, 9, 2] = 0.0
    kp[:, 9, 1] = np.arange(8) * 0.019  # moves 1.9 cm per frame on the ground: still contact
    assert contact_labels(kp)[:, 1].tolist() == [1] * 8


def test_foot_height_offset_ignores_a_few_frames_through_the_floor():
    """A reference on the floor (feet at 0, in the air at 0.3 m for 40 frames) and an output 5 cm above it whose
    feet sink 20 cm below the floor for 10 of 100 frames: the output sits 5 cm up, which the median rule says
    exactly; the 5th percentile of the output's lowest foot reads the dip (-15 cm)."""
    ref = np.ones((100, 26, 3))  # every keypoint high; the feet (FOOT_POINTS) set below
    feet = [3, 4, 5, 8, 9, 10]
    ref[:, feet, 2] = 0.0
    ref[30:70, feet, 2] = 0.3
    out = ref.copy()
    out[..., 2] += 0.05
    out[10:20, feet, 2] -= 0.2
    assert foot_height_offset(out, ref) == pytest.approx(0.05)
    assert ground_height(out) == pytest.approx(-0.15)
    out[:, 4, 2] -= 0.01  # the lowest foot point is what counts: one point 1 cm lower moves it by 1 cm
    assert foot_height_offset(out, ref) == pytest.approx(0.04)


def test_resample_and_windows():
    t = 100
    q = state.identity_q(t, dtype=torch.float64).numpy()
    q[:, 0] = np.arange(t) * 0.01 + 5.0  # root walks along x from x = 5
    kp = np.zeros((t, 26, 3))
    kp[:, :, 0] = q[:, :1]
    s = Sequence(q, kp, q.copy(), np.ones((t, 2)), 50.0, {})
    r = resample(s, 25.0)
    assert r.n_frames == 50 and np.allclose(r.q[1, 0], 5.02)
    r2 = resample(s, 30.0)  # non-integer ratio: interpolation
    assert np.allclose(r2.q[:, 0], 5.0 + np.arange(r2.n_frames) / 30.0 * 0.5)
    w = make_windows([r], window=20, stride=10, align="window")
    assert w["q"].shape == (4, 20, 67) and w["keypoints"].shape == (4, 20, 26, 3)
    assert np.allclose(w["q"][:, 0, 0], 0.0)  # first-frame root at the origin
    assert np.allclose(w["keypoints"][1, 0, :, 0], 0.0)
    assert np.allclose(w["q"][2, 5, 0], 0.1)
    with pytest.raises(ValueError, match="lower dataset.window"):
        make_windows([r], window=80, stride=10, align="window")


def _drifting_recording(t=60):
    """GT walking along +x at 1 m/s (25 Hz); the observation drifts 1 cm/frame along y and floats 5 cm."""
    q = state.identity_q(t, dtype=torch.float64).numpy()
    q[:, 0] = 2.0 + np.arange(t) / 25.0
    q[:, 2] = 0.9
    obs = q.copy()
    obs[:, 1] += 0.01 * np.arange(t)
    obs[:, 2] += 0.05
    kp = np.repeat(q[:, None, :3], 26, 1)
    return Sequence(q, kp, obs, np.ones((t, 2)), 25.0, {"name": "drift"})


def test_recording_alignment_keeps_drift_visible():
    """Paper protocol: align the whole recording at frame 0, then cut; per-window alignment hides the drift."""
    seq = _drifting_recording()
    per_window = make_windows([seq], 20, 20, "window")
    recording = make_windows([seq], 20, 20, "recording")
    # hand-worked: window 2 starts at frame 40, where the observation has drifted 0.40 m in y
    gap_w = recording["observation"][2, 0, 1] - recording["q"][2, 0, 1]
    assert np.isclose(gap_w, 0.40) and np.isclose(per_window["observation"][2, 0, 1] - per_window["q"][2, 0, 1], 0)
    assert np.isclose(recording["q"][0, 0, 0], 0) and np.isclose(recording["q"][2, 0, 0], 40 / 25.0)
    # the observation's height is shifted to the ground truth's at frame 0 (the authors' data_gen.py)
    assert np.allclose(recording["observation"][:, :, 2], 0.9) and np.allclose(per_window["observation"][:, :, 2], 0.95)
    with pytest.raises(ValueError, match="dataset.align must be one of"):
        make_windows([seq], 20, 20, "nope")


def test_valid_mask_roundtrips_and_defaults(tmp_path):
    seq = _drifting_recording(10)
    seq.valid = np.array([1, 1, 0, 0, 1, 1, 1, 1, 1, 1.0])
    save_sequences(tmp_path / "v.npz", [seq, _drifting_recording(5)])
    a, b = load_sequences(tmp_path / "v.npz")
    assert a.valid.tolist() == seq.valid.tolist() and b.valid.tolist() == [1.0] * 5
    w = make_windows([a], 5, 5, "window")
    assert w["valid"].tolist() == [[1, 1, 0, 0, 1], [1] * 5]
    seq.valid = np.full(10, 2.0)
    with pytest.raises(DataError, match="field 'valid': expected a 0/1 mask"):
        validate_sequence(seq, "x.npz")


def test_missing_observation_means_no_kalman_update():
    """valid = 0: the filtered state is the physics prediction (K masked); valid = 1: the observation pulls."""
    from osdbench.method.system import OSDSystem
    from osdbench.plumbing.config import compose

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=classical_kf", "filter.ratio=1"])).eval()
    t = 8
    q = torch.as_tensor(_drifting_recording(t).observation, dtype=torch.float32)[None]
    obs = q.clone()
    obs[:, 3:, 0] += 0.3  # an observation jump the filter would follow
    with torch.no_grad():
        missing = torch.ones(1, t)
        missing[:, 3:] = 0
        out_missing = system.rollout(obs, missing)
        out_seen = system.rollout(obs)
    assert torch.allclose(out_missing["q"][:, 3:], out_missing["q_pred"][:, 3:], atol=1e-6)
    assert torch.allclose(out_missing["q"][:, :3], out_seen["q"][:, :3])
    assert (out_seen["q"][:, 3:, 0] - out_missing["q"][:, 3:, 0]).abs().min() > 0.05


def _observation_cfg(name: str) -> dict:
    from omegaconf import OmegaConf

    from osdbench.plumbing.config import compose

    return OmegaConf.to_container(compose([f"observation={name}"]).observation, resolve=True)


def test_domain_randomisation_draws_each_sequence_its_own_estimator():
    """observation=randomized: each sequence's noise scales are the calibrated ones times one intensity and a
    factor per key, within the configured ranges, shares at most 1, and a fixed offset of its own; the same
    generator gives the same draw, and trace_like (randomize: null) draws nothing extra."""
    from osdbench.data import observation as ob

    base = {**ob.SYSTEMATIC_DEFAULTS, **_observation_cfg("trace_like")}
    rnd = {**ob.SYSTEMATIC_DEFAULTS, **_observation_cfg("randomized")}
    spec = rnd["randomize"]
    lo = spec["intensity"][0] * spec["per_key"][0]
    hi = spec["intensity"][1] * spec["per_key"][1]
    draws = [ob.randomized(rnd, np.random.default_rng(s)) for s in range(40)]
    for d in draws:
        for k in spec["keys"]:
            ratio = d[k] / base[k]
            assert lo - 1e-9 <= ratio <= hi + 1e-9 or (k in ob.SHARES and d[k] == 1.0), (k, ratio)
    jitter = np.array([d["jitter"] / base["jitter"] for d in draws])
    assert jitter.min() < 0.3 and jitter.max() > 2.0  # the range is used, not one value
    assert len({d["definition_seed"] for d in draws}) == len(draws)
    assert ob.randomized(rnd, np.random.default_rng(5)) == ob.randomized(rnd, np.random.default_rng(5))
    assert ob.randomized(base, np.random.default_rng(5)) is base
    q, *_ = generate_clip("walk", np.random.default_rng(0), 1.0, seconds=1.0)
    a, _ = ob.observe(q, np.random.default_rng(1), 50.0, base)
    b, _ = ob.observe(q, np.random.default_rng(1), 50.0, {k: v for k, v in base.items() if k != "randomize"})
    np.testing.assert_array_equal(a, b)  # a config from before the key observes exactly as before
    c, _ = ob.observe(q, np.random.default_rng(1), 50.0, rnd)
    assert not np.allclose(a, c)


def test_randomising_a_key_the_observation_model_lacks_is_one_line():
    from osdbench.data import observation as ob

    rnd = {**ob.SYSTEMATIC_DEFAULTS, **_observation_cfg("randomized")}
    rnd["randomize"] = {**rnd["randomize"], "keys": ["jitter", "jiter"]}
    with pytest.raises(ValueError, match=r"observation.randomize.keys: 'jiter' not a numeric key"):
        ob.randomized(rnd, np.random.default_rng(0))


def test_scale_ambiguity_moves_the_root_along_the_camera_ray_and_keeps_the_legs():
    """depth_scale_gain with every random error off: a body of bone scale s is placed at d / s along its camera
    rays (root - camera scaled by 1 / s, hand-worked), with the feet put against the ground first, so the joint
    angles stay the truth's (the snaps see no error); after the first-frame alignment the root's path is the
    truth's scaled by 1 / s."""
    from osdbench.data import observation as ob
    from osdbench.data.windows import align_first_frame

    cfg = {**ob.SYSTEMATIC_DEFAULTS, **_observation_cfg("trace_like")}
    for k in ("jitter", "root_jitter", "depth_drift", "lateral_drift", "pose_bias", "burst_rate", "float_height",
              "root_rot_noise", "root_flip_rate", "definition_offset", "mean_pose_shrinkage", "motion_lag",
              "depth_jitter", "depth_pose_error"):
        cfg[k] = 0.0
    assert cfg["depth_scale_gain"] == 1.0 and cfg["ground_snap"] > 0 and cfg["foot_snap"] > 0
    q, *_ = generate_clip("walk", np.random.default_rng(0), 1.0, seconds=2.0)
    s = 0.85
    q_hat, cam = ob.observe(q, np.random.default_rng(3), 50.0, cfg, bone_scale=s)
    c = np.asarray(cam["camera_position"])
    root, root_hat = q[:, state.ROOT_POS], q_hat[:, state.ROOT_POS]
    np.testing.assert_allclose(root_hat - c, (root - c) / s, atol=1e-9)
    np.testing.assert_allclose(q_hat[:, state.JOINT_ANGLES], q[:, state.JOINT_ANGLES], atol=1e-9)
    (aligned,) = align_first_frame(q_hat)
    (truth,) = align_first_frame(q)
    np.testing.assert_allclose(aligned[:, :2], truth[:, :2] / s, atol=1e-9)  # a small subject's steps look long
    same, _ = ob.observe(q, np.random.default_rng(3), 50.0, cfg, bone_scale=1.0)
    np.testing.assert_allclose(same, q, atol=1e-9)  # the average body: no scale error
