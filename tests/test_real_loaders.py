"""Real-protocol loaders on faithful miniature copies of the real files (tests/real_formats.py): a known
world-frame walk goes through the datasets' forward conventions and must come back out of the loaders."""

import pickle

import numpy as np
import pytest
import real_formats as rf
import torch
from scipy.spatial.transform import Rotation

from osdbench.cli import main
from osdbench.core import state
from osdbench.core.skeleton import KEYPOINT_NAMES, Skeleton
from osdbench.data import conventions as cv
from osdbench.data import trace
from osdbench.data.contacts import contact_labels
from osdbench.data.fit3d import fit3d
from osdbench.data.h36m import h36m
from osdbench.data.schema import DataError
from osdbench.data.sportspose import sportspose
from osdbench.plumbing.config import compose
from osdbench.simulators.kinematics import forward_kinematics

IK = "dataset.ik_iters=300"
#: the known motion (a CMU walk on the default bones) is not on a floor (its toes dip 7 cm below z = 0): the
#: round trips of axes and joint orders fit it without the foot terms; the feet have their own tests
NO_FEET = "dataset.ik_feet.enabled=false"


@pytest.fixture(scope="module")
def motion():
    return rf.known_motion()


def _fk(q):
    return forward_kinematics(torch.from_numpy(q), torch.from_numpy(Skeleton().offsets)).numpy()


def _check_roundtrip(seq, q50, kp50, joint_map, frames=None):
    """Loaded sequence vs the known motion at the kept (odd 0-based) 50 Hz frames."""
    frames = np.arange(1, len(q50), 2) if frames is None else frames
    kp = kp50[frames]
    assert seq.n_frames == len(frames) and seq.fps == 25.0
    ids = joint_map.ids
    before_ik = np.linalg.norm(seq.keypoints[:, ids] - kp[:, ids], axis=-1)
    assert before_ik.max() < 0.005, before_ik.max()          # <= 5 mm before IK
    after_ik = np.linalg.norm(_fk(seq.q)[:, ids] - kp[:, ids], axis=-1)
    assert after_ik.mean() < 0.025, after_ik.mean()           # <= 25 mm after IK
    ok = seq.valid > 0
    obs_kp = _fk(seq.observation)
    assert np.linalg.norm(obs_kp[ok] - kp[ok], axis=-1).max() < 1e-3  # TRACE observation = the known motion
    return ok


def test_joint_maps_send_each_named_joint_to_the_same_name():
    """Hand-written oracle: dataset joint -> our keypoint name, spine chain included."""
    h17 = {0: "root", 1: "r_hip", 2: "r_knee", 3: "r_ankle", 4: "l_hip", 5: "l_knee", 6: "l_ankle", 7: "thorax",
           8: "neck", 9: "head", 10: "head_top", 11: "l_shoulder", 12: "l_elbow", 13: "l_wrist", 14: "r_shoulder",
           15: "r_elbow", 16: "r_wrist"}
    for jm in (cv.H36M17, cv.FIT3D25):
        got = {src[0]: KEYPOINT_NAMES[k] for k, src in zip(jm.ids, jm.sources)}
        assert got == h17
    h32 = {0: "root", 1: "r_hip", 3: "r_ankle", 4: "r_foot", 6: "l_hip", 11: "spine", 12: "thorax", 13: "neck",
           14: "head", 15: "head_top", 17: "l_shoulder", 19: "l_wrist", 25: "r_shoulder", 27: "r_wrist"}
    got32 = {src[0]: KEYPOINT_NAMES[k] for k, src in zip(cv.H36M32.ids, cv.H36M32.sources)}
    assert all(got32[j] == name for j, name in h32.items())
    coco = {5: "l_shoulder", 6: "r_shoulder", 9: "l_wrist", 10: "r_wrist", 11: "l_hip", 12: "r_hip",
            15: "l_ankle", 16: "r_ankle"}
    got_coco = {tuple(src): KEYPOINT_NAMES[k] for k, src in zip(cv.COCO17.ids, cv.COCO17.sources)}
    assert all(got_coco[(j,)] == name for j, name in coco.items())
    assert got_coco[(11, 12)] == "root" and got_coco[(3, 4)] == "head"
    assert cv.COCO17.source_of("l_knee") == ["left_knee"] and cv.H36M17.source_of("thorax") == ["Spine1"]


def test_h36m_camera_convention_matches_a_hand_case():
    # R = Rx(a) Ry(b) Rz(c); a quarter turn about z maps world x to camera -y... checked on a point
    r = cv.h36m_rotation([0.0, 0.0, np.pi / 2])
    assert np.allclose(r @ [1.0, 0, 0], [0, 1.0, 0])
    ang, centre = rf._look_at(1.0)
    cam = cv.Camera(cv.h36m_rotation(ang), centre)
    assert np.allclose(cam.to_camera(np.zeros(3)), [0, 0, np.linalg.norm(centre)], atol=1e-9)  # origin on the axis
    assert np.allclose(cam.to_world(cam.to_camera(np.eye(3))), np.eye(3))
    assert np.allclose(cv.image_rotation(1) @ [0, 1.0, 0], [-1.0, 0, 0])  # x' = -y


@pytest.mark.parametrize("camera_source", ["metadata", "npy"])
def test_h36m_roundtrip_camera_frame_to_world(tmp_path, motion, camera_source):
    q50, kp50 = motion
    rf.write_h36m_cameras(tmp_path, ["S9"], camera_source)
    rf.write_h36m(tmp_path, q50, kp50, missing=(21,), bystander_frames=30,
                  trace_naming="authors" if camera_source == "npy" else "video")
    cfg = compose(["dataset=h36m", f"dataset.root={tmp_path}", IK, "dataset.test_subjects=[S9]",
                   "dataset.train_subjects=[]", "dataset.actions=[Walking]", "dataset.subactions=[1]"])
    seqs = h36m(cfg)
    assert len(seqs) == 1 and seqs[0].meta["camera"] == "60457274" and seqs[0].meta["split"] == "test"
    ok = _check_roundtrip(seqs[0], q50, kp50, cv.H36M32)
    # video frame 21 (0-based, kept) has no detection of the subject: invalid, holding frame 20's observation
    row = list(np.arange(1, 80, 2)).index(21)
    assert not ok[row] and ok.sum() == len(ok) - 1
    assert np.abs(_fk(seqs[0].observation[row:row + 1])[0] - kp50[20]).max() < 1e-3
    assert seqs[0].meta["trace_track"] == 1  # the subject, not the bystander (track 2)


def test_h36m_subsampled_files(tmp_path, motion):
    q50, kp50 = motion
    rf.write_h36m_cameras(tmp_path, ["S9"])
    base = ["dataset=h36m", f"dataset.root={tmp_path}", IK, "dataset.test_subjects=[S9]", "dataset.train_subjects=[]",
            "dataset.actions=[Walking]", "dataset.subactions=[1]"]
    # every other frame: 1-based frames 1, 3, 5 = 0-based 0, 2, 4 -> kept as they are (25 Hz), with a warning
    rf.write_h36m(tmp_path, q50, kp50, step=2)
    seqs = h36m(compose(base))
    _check_roundtrip(seqs[0], q50, kp50, cv.H36M32, frames=np.arange(0, 80, 2))
    # stock h36m-fetch (every 5th / 64th frame): refused with the fix
    rf.write_h36m(tmp_path, q50, kp50, step=5)
    with pytest.raises(DataError, match=r"annot.h5: field 'frame': every 5th frame .* keeping every frame"):
        h36m(compose(base))


def test_fit3d_roundtrip_video_longer_than_mocap(tmp_path, motion):
    q50, kp50 = motion
    rf.write_fit3d(tmp_path / "train", q50, kp50, extra_video_frames=12)
    cfg = compose(["dataset=fit3d", f"dataset.root={tmp_path / 'train'}", IK, NO_FEET, "dataset.test_subjects=[s09]",
                   "dataset.train_subjects=[]", "dataset.actions=[squat]"])
    seqs = fit3d(cfg)
    assert len(seqs) == 1 and seqs[0].meta["trace_rows_after_mocap"] == 12
    assert _check_roundtrip(seqs[0], q50, kp50, cv.FIT3D25).all()


@pytest.mark.parametrize("layout", ["authors", "inside"])
def test_fit3d_finds_trace_beside_train_without_keys(tmp_path, motion, layout, capsys):
    """The authors' data_gen.py keeps fit3d/TRACE_results beside train/; TRACE_results inside train/ is the
    fallback. `data check` names the folder it read."""
    q50, kp50 = motion
    rf.write_fit3d(tmp_path / "fit3d" / "train", q50, kp50, trace_layout=layout)
    args = ["dataset=fit3d", f"dataset.root={tmp_path / 'fit3d' / 'train'}", "dataset.test_subjects=[s09]",
            "dataset.train_subjects=[]", "dataset.actions=[squat]"]
    assert main(["data", "check"] + args) == 0
    where = tmp_path / "fit3d" / ("TRACE_results" if layout == "authors" else "train/TRACE_results")
    assert f"TRACE results: 1 file(s) under {where}" in capsys.readouterr().out


def _expected_25hz(q90, kp90):
    """The known motion (written at 90 Hz) at 25 Hz: interpolated at t = 0, 0.04, ... s."""
    t90 = np.arange(len(kp90)) / 90.0
    t25 = np.arange(int(np.floor(t90[-1] * 25 + 1e-9)) + 1) / 25.0
    flat = kp90.reshape(len(kp90), -1)
    return np.stack([np.interp(t25, t90, flat[:, i]) for i in range(flat.shape[1])], 1).reshape(len(t25), 26, 3)


def test_sportspose_roundtrip_coco_z_down_rotated_view(tmp_path):
    q90, kp90 = rf.known_motion(144, fps=90.0)
    rf.write_sportspose(tmp_path, q90, kp90)
    overrides = ["dataset=sportspose", f"dataset.root={tmp_path}", IK, NO_FEET, "dataset.test_subjects=[S12]",
                 "dataset.train_subjects=[]", "dataset.recordings=[tennis0020]"]
    cfg = compose(overrides)
    seqs = sportspose(cfg)
    seq, kp = seqs[0], _expected_25hz(q90, kp90)
    assert len(seqs) == 1 and seq.meta["action"] == "tennis" and seq.meta["clock"] == "timestamps"
    assert seq.n_frames == len(kp) and seq.fps == 25.0
    ids = cv.COCO17.ids
    assert np.linalg.norm(seq.keypoints[:, ids] - kp[:, ids], axis=-1).max() < 0.005
    assert np.linalg.norm(_fk(seq.q)[:, ids] - kp[:, ids], axis=-1).mean() < 0.025
    assert np.linalg.norm(_fk(seq.observation) - kp, axis=-1).max() < 0.005  # TRACE observation = the known motion
    # the rotation of the view matters: ignoring it puts the observation somewhere else
    bad = sportspose(compose(overrides + ["dataset.trace_video_rotated=false"]))
    assert np.linalg.norm(bad[0].observation[:, :3] - seq.observation[:, :3], axis=-1).mean() > 0.5


def _walking_pace(seq) -> float:
    root = seq.keypoints[:, 0, :2]
    return float(np.linalg.norm(root[-1] - root[0]) / ((seq.n_frames - 1) / seq.fps))


SPORTSPOSE_ONE = ["dataset=sportspose", "dataset.test_subjects=[S12]", "dataset.train_subjects=[]",
                  "dataset.recordings=[tennis0020]"]
CLOCK_ONLY = ["dataset.ik_iters=20", NO_FEET]  # the pace is the measured root's: the fit does not matter


@pytest.mark.parametrize("timing", ["times_ms", "video_index", "none"])
def test_sportspose_90hz_recording_walks_at_its_pace(tmp_path, timing, caplog):
    """A 1.2 m/s walk captured at 90 Hz loads at 1.2 m/s (within 2 %) with no configuration: on its
    timestamps, on its frame counter, or without a timing file at the configured 90 Hz."""
    kp, _ = rf.planted_walk(90.0, 3.0, speed=1.2)
    rf.write_sportspose(tmp_path, rf.standing_q(kp), kp, fps=90.0, timing=timing)
    with caplog.at_level("WARNING", logger="osdbench.data"):
        seq = sportspose(compose(SPORTSPOSE_ONE + CLOCK_ONLY + [f"dataset.root={tmp_path}"]))[0]
    assert abs(_walking_pace(seq) / 1.2 - 1) < 0.02, _walking_pace(seq)
    assert seq.fps == 25.0 and seq.n_frames == 76
    assert seq.meta["clock"] == ("90 Hz" if timing == "none" else "timestamps")
    assert "clock runs at" not in caplog.text


def test_sportspose_clock_mismatch_warns_and_authors_rate_is_slow(tmp_path, caplog):
    kp, _ = rf.planted_walk(90.0, 3.0, speed=1.2)
    rf.write_sportspose(tmp_path, rf.standing_q(kp), kp, fps=90.0)
    base = SPORTSPOSE_ONE + CLOCK_ONLY + [f"dataset.root={tmp_path}"]
    with caplog.at_level("WARNING", logger="osdbench.data"):
        seq = sportspose(compose(base + ["dataset.source_fps=50"]))[0]
    assert "times_ms[3]': the recording's clock runs at 90.0 Hz but dataset.source_fps is 50" in caplog.text
    assert abs(_walking_pace(seq) / 1.2 - 1) < 0.02  # the timestamps win
    # the authors' reading (50 Hz, odd frames): the same walk at 1.2 * 50 / 90 = 0.67 m/s
    authors = sportspose(compose(base + ["dataset.timing=source_fps", "dataset.source_fps=50"]))[0]
    assert abs(_walking_pace(authors) / (1.2 * 50 / 90) - 1) < 0.02


def test_sportspose_bad_timing_file_names_the_field(tmp_path):
    kp, _ = rf.planted_walk(90.0, 1.0)
    rf.write_sportspose(tmp_path, rf.standing_q(kp), kp, fps=90.0)
    timing = tmp_path / "data/indoors/S12/tennis/tennis0020_timing.pkl"
    info = pickle.loads(timing.read_bytes())
    info["times_ms"][3] = info["times_ms"][3][::-1].copy()
    timing.write_bytes(pickle.dumps(info))
    with pytest.raises(DataError, match=r"tennis0020_timing.pkl: field 'times_ms\[3\]': timestamps not increasing"):
        sportspose(compose(SPORTSPOSE_ONE + [f"dataset.root={tmp_path}"]))


@pytest.mark.parametrize("name", ["fit3d", "sportspose"])
def test_ground_truth_feet_on_the_floor_after_ik(tmp_path, name):
    """A walk whose feet are planted on the floor, written in the dataset's format: after the ground-truth
    fit the lowest foot point during stance is within 1.5 cm of the floor, never more than 1 cm below it,
    and the contact labels agree with the true ones (the paper's rule on the true feet) >= 95 %.
    Without the foot terms the fit fails the floor check (the test can fail)."""
    fps = 50.0 if name == "fit3d" else 90.0
    kp, stance = rf.planted_walk(fps, 2.2, speed=1.2)  # two gait cycles and a bit: two stances per foot
    if name == "fit3d":
        rf.write_fit3d(tmp_path / "train", rf.standing_q(kp), kp, extra_video_frames=0)
        args = ["dataset=fit3d", f"dataset.root={tmp_path / 'train'}", "dataset.test_subjects=[s09]",
                "dataset.train_subjects=[]", "dataset.actions=[squat]"]
        load, rows = fit3d, np.arange(1, len(kp), 2)
    else:
        rf.write_sportspose(tmp_path, rf.standing_q(kp), kp, fps=fps)
        args = SPORTSPOSE_ONE + [f"dataset.root={tmp_path}"]
        load, rows = sportspose, None
    truth = kp[rows] if rows is not None else _expected_25hz(None, kp)
    true_contacts = contact_labels(truth)

    def floor_figures(seq):
        feet = seq.keypoints[:, [3, 4, 5, 8, 9, 10], 2].reshape(-1, 2, 3)
        lowest = feet.min(-1)
        return np.abs(lowest[true_contacts > 0]).max(), -feet.min(), (seq.contacts == true_contacts).mean()

    seq = load(compose(args))[0]
    assert seq.n_frames == len(truth)
    on_floor, below, agree = floor_figures(seq)
    assert on_floor <= 0.015 and below <= 0.010 and agree >= 0.95, (on_floor, below, agree)
    assert seq.meta["contacts_from"] == "fitted feet" and seq.meta["below_floor_mm"] <= 10
    free = load(compose(args + ["dataset.ik_feet.enabled=false", "dataset.ik_iters=100"]))[0]
    on_floor_free, below_free, _ = floor_figures(free)
    assert on_floor_free > 0.015 or below_free > 0.010, (on_floor_free, below_free)


def test_trace_reader_places_detections_and_picks_the_track(tmp_path, motion):
    q50, _ = motion
    cam = cv.Camera(*(lambda a, c: (cv.h36m_rotation(a), c))(*rf._look_at(0.3)))
    path = tmp_path / "v.npz"
    rf.write_trace(path, q50[:20], cam, missing=(3, 4), bystander_frames=20)
    tr = trace.read_trace(path, 20)  # auto: the most detected track (the bystander's 20 beat the subject's 18)
    assert tr.track_id == 2
    tr = trace.read_trace(path, 20, track=1)
    assert tr.valid.tolist() == [i not in (3, 4) for i in range(20)]
    assert np.allclose(tr.cam_trans[3], tr.cam_trans[2]) and np.allclose(tr.cam_trans[4], tr.cam_trans[2])
    with pytest.raises(DataError, match="no track 7"):
        trace.read_trace(path, 20, track=7)
    with pytest.raises(DataError, match="file not found; run TRACE"):
        trace.read_trace(tmp_path / "x.npz", 5)
    np.savez(tmp_path / "bad.npz", outputs=np.array({"cam_trans": np.zeros((3, 2))}, dtype=object))
    with pytest.raises(DataError, match=r"outputs.cam_trans': expected shape \(N, 3\)"):
        trace.read_trace(tmp_path / "bad.npz", 3)


def test_trace_cam_trans_is_the_pelvis():
    """Zero pose 5 m in front of a camera: the root sits at cam_trans itself (no SMPL pelvis offset)."""
    r = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # world -> camera, looking along +y
    cam = cv.Camera(r, [0.0, -5.0, 1.0])
    q = trace.smpl_to_q(np.array([[0.0, 0.0, 5.0]]), np.zeros((1, 72)), cam.rotation_to_ours, cam.to_world)
    assert np.allclose(q[0, :3], [0.0, 0.0, 1.0])
    rot = state.quat_to_matrix(state.root_quat(torch.from_numpy(q))).numpy()[0]
    assert np.allclose(rot, r.T @ trace.SMPL_TO_OURS.T)  # SMPL body frame seen by a y-down camera
    # thorax: the authors' mapping uses spine3 alone, `compose` multiplies spine2 in
    th = np.zeros((1, 72))
    th[0, 18:21] = [0.3, 0, 0]  # spine2 (SMPL joint 6)
    a = trace.smpl_to_q(np.ones((1, 3)), th, cam.rotation_to_ours, cam.to_world, "authors")
    b = trace.smpl_to_q(np.ones((1, 3)), th, cam.rotation_to_ours, cam.to_world, "compose")
    thorax = slice(6 + 9 * 3, 6 + 10 * 3)
    assert np.allclose(a[0, thorax], 0) and not np.allclose(b[0, thorax], 0)
    assert np.isclose(Rotation.from_matrix(state.euler_zxy_to_matrix(torch.from_numpy(b[0, thorax])).numpy())
                      .magnitude(), 0.3)


def test_data_build_and_check_commands(tmp_path, motion, capsys):
    q50, kp50 = motion
    root = tmp_path / "h36m"
    root.mkdir()
    rf.write_h36m_cameras(root, ["S9"])
    rf.write_h36m(root, q50, kp50)
    common = [f"dataset.root={root}", "dataset.ik_iters=50", "dataset.test_subjects=[S9]",
              "dataset.train_subjects=[]", "dataset.subactions=[1]", f"cache_dir={tmp_path / 'cache'}",
              f"reports_dir={tmp_path / 'reports'}"]
    assert main(["data", "build", "dataset=h36m", "dataset.actions=[Walking]"] + common) == 0
    assert "h36m: 1 sequences, 40 frames" in capsys.readouterr().out
    fit = (tmp_path / "reports" / "h36m_ground_truth_fit.md").read_text()
    assert "| S9_Walking-1_60457274 | test |" in fit and "measured feet" in fit  # H36M measures the toes
    assert main(["data", "check", "dataset=h36m", "dataset.actions=[Walking]"] + common) == 0
    # a second action of the protocol is missing: check lists it and exits 1, build refuses with the hint
    assert main(["data", "check", "dataset=h36m", "dataset.actions=[Walking,Greeting]"] + common) == 1
    out = capsys.readouterr().out
    assert "1 missing, 1 ok" in out and "Greeting-1/annot.h5: file not found" in out
    assert main(["data", "build", "dataset=h36m", "dataset.actions=[Walking,Greeting]"] + common) == 1
    assert "osdbench data check dataset=h36m" in capsys.readouterr().err
    for name, writer, extra in (
            ("fit3d", rf.write_fit3d, ["dataset.test_subjects=[s09]", "dataset.actions=[squat]"]),
            ("sportspose", rf.write_sportspose, ["dataset.test_subjects=[S12]", "dataset.recordings=[tennis0020]"])):
        r = tmp_path / name / ("train" if name == "fit3d" else "")
        r.mkdir(parents=True)
        writer(r, q50, kp50)
        args = [f"dataset={name}", f"dataset.root={r}", "dataset.ik_iters=50", "dataset.train_subjects=[]",
                f"cache_dir={tmp_path / 'cache'}", f"reports_dir={tmp_path / 'reports'}"] + extra
        assert main(["data", "build"] + args) == 0
        assert "below_floor_mm" in (tmp_path / "reports" / f"{name}_ground_truth_fit.md").read_text()
        assert main(["data", "check"] + args) == 0


def test_data_check_marks_a_corrupt_annot_bad_once(tmp_path, motion, capsys):
    """A damaged annot.h5 is "bad" (not "missing"), and its problem is listed once, not once per camera."""
    q50, kp50 = motion
    rf.write_h36m_cameras(tmp_path, ["S9"])
    rf.write_h36m(tmp_path, q50, kp50)
    (tmp_path / "processed/S9/Walking-1/annot.h5").write_bytes(b"not hdf5" * 100)
    assert main(["data", "check", "dataset=h36m", f"dataset.root={tmp_path}", "dataset.test_subjects=[S9]",
                 "dataset.train_subjects=[]", "dataset.actions=[Walking]", "dataset.subactions=[1]",
                 "dataset.train_cameras=[54138969,60457274]", "dataset.test_cameras=[54138969,60457274]"]) == 1
    out = capsys.readouterr().out
    assert " bad" in out and "missing" not in out and out.count("not a readable HDF5 file") == 1


@pytest.mark.parametrize("name", ["h36m", "fit3d", "sportspose"])
def test_missing_root_says_what_to_download(tmp_path, name):
    cfg = compose([f"dataset={name}", f"dataset.root={tmp_path / 'nowhere'}"])
    with pytest.raises(DataError, match="download"):
        {"h36m": h36m, "fit3d": fit3d, "sportspose": sportspose}[name](cfg)


def test_h36m_units_and_camera_source_errors(tmp_path, motion):
    q50, kp50 = motion
    (tmp_path / "processed").mkdir()
    with pytest.raises(DataError, match="metadata.xml: file not found"):
        h36m(compose(["dataset=h36m", f"dataset.root={tmp_path}"]))
    rf.write_h36m_cameras(tmp_path, ["S9"])
    rf.write_h36m(tmp_path, q50, kp50 / 1000.0)  # poses written in metres, not mm
    with pytest.raises(DataError, match="looks like metres; expected millimetres"):
        h36m(compose(["dataset=h36m", f"dataset.root={tmp_path}", "dataset.test_subjects=[S9]",
                      "dataset.train_subjects=[]", "dataset.actions=[Walking]", "dataset.subactions=[1]"]))
