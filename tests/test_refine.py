"""``osdbench refine``: input formats and their errors, and the BVH read back by bvhio (an independent FK)."""

import numpy as np
import pytest
import torch

from osdbench.core.skeleton import KEYPOINT_NAMES, Skeleton
from osdbench.data.schema import DataError
from osdbench.data.synthetic import generate_clip
from osdbench.jobs import refine
from osdbench.simulators.kinematics import forward_kinematics


def test_bvh_reads_back_with_bvhio_to_the_same_joint_positions(tmp_path):
    import bvhio

    q, _kp, _c, sk = generate_clip("jump", np.random.default_rng(1), 1.04, seconds=1.0)
    offsets = Skeleton.scaled(1.04).offsets
    path = refine.write_bvh(tmp_path / "m.bvh", q, offsets, 50.0)
    ours = forward_kinematics(torch.from_numpy(q), torch.from_numpy(offsets)).numpy()
    want = ours @ refine.TO_BVH.T * 100.0  # Y up, centimetres
    root = bvhio.readAsHierarchy(str(path))
    joints = {j[0].Name: j[0] for j in root.layout()}
    assert len(root.Keyframes) == len(q)
    named = [k for k, n in enumerate(KEYPOINT_NAMES) if n in joints]  # every keypoint but the 5 end sites
    assert len(named) == 21
    worst = 0.0
    for f in range(0, len(q), 7):
        root.loadPose(f)
        got = np.array([np.asarray(joints[KEYPOINT_NAMES[k]].PositionWorld, dtype=float) for k in named])
        worst = max(worst, float(np.abs(got - want[f, named]).max()))
    assert worst < 0.1  # cm: 1 mm


#: Human3.6M's 17 joints in the dataset's own order (pelvis; right hip, knee, ankle; left hip, knee, ankle; spine
#: (thorax), neck, head, head top; left shoulder, elbow, wrist; right shoulder, elbow, wrist), named by the
#: proxy keypoint each one is -- written here from the dataset's definition, not from osdbench's conventions
H36M17_AS_OURS = ("root", "r_hip", "r_knee", "r_ankle", "l_hip", "l_knee", "l_ankle", "thorax", "neck", "head",
                  "head_top", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")


def _h36m_joints(kp: np.ndarray) -> np.ndarray:
    return kp[:, [KEYPOINT_NAMES.index(n) for n in H36M17_AS_OURS]]


def test_h36m_joints_are_fitted_by_name_right_leg_first(tmp_path):
    """Joints in Human3.6M's order (right leg first) reach the IK at the right keypoints: the fitted pose
    puts each input joint back where it was (a swapped leg pair would leave each knee ~10 cm off)."""
    q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(5), 1.0, seconds=0.5)
    joints = _h36m_joints(kp)
    np.save(tmp_path / "joints.npy", joints)
    seq = refine.read_input(tmp_path / "joints.npy", "z")
    assert seq.kind == "h36m17"
    q_fit, log_scale = refine.to_states(seq, 50.0, iters=200)
    fitted = forward_kinematics(torch.from_numpy(q_fit),
                                torch.from_numpy(Skeleton().offsets * np.exp(log_scale)[:, None])).numpy()
    got = _h36m_joints(fitted)
    err = np.linalg.norm(got - joints, axis=-1)  # (T, 17) m
    knees = [H36M17_AS_OURS.index("r_knee"), H36M17_AS_OURS.index("l_knee")]
    assert err.mean() < 0.015 and err[:, knees].mean() < 0.015, (err.mean(), err[:, knees].mean())


def test_read_input_formats_and_errors(tmp_path):
    q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(2), 1.0, seconds=1.0)
    np.save(tmp_path / "states.npy", q)
    seq = refine.read_input(tmp_path / "states.npy", "z")
    assert seq.kind == "states" and seq.values.shape == q.shape
    joints = _h36m_joints(kp)
    y_up = joints[..., [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # (x, z, -y): a y-up frame
    np.savez(tmp_path / "joints.npz", joints3d=y_up)
    seq = refine.read_input(tmp_path / "joints.npz", "y")
    assert seq.kind == "h36m17"
    np.testing.assert_allclose(seq.values, joints, atol=1e-12)  # back in our z-up frame
    np.save(tmp_path / "bad.npy", np.zeros((10, 12, 3)))
    with pytest.raises(DataError, match=r"bad.npy: joints of shape \(10, 12, 3\)"):
        refine.read_input(tmp_path / "bad.npy", "z")
    (tmp_path / "x.csv").write_text("1,2\n")
    with pytest.raises(DataError, match="unknown format '.csv'"):
        refine.read_input(tmp_path / "x.csv", "z")
    np.savez(tmp_path / "two.npz", a=q, b=q)
    with pytest.raises(DataError, match="no array named"):
        refine.read_input(tmp_path / "two.npz", "z")
    with pytest.raises(ValueError, match="--up-axis must be one of"):
        refine.read_input(tmp_path / "states.npy", "w")


def test_refine_end_to_end_with_a_row_without_training(tmp_path):
    """A Gaussian-smoothing row (nothing to train) over a noisy clip: the three files, the frame count at the
    row's rate, a too-short input refused."""
    from omegaconf import OmegaConf

    from osdbench.plumbing import outputs
    from osdbench.plumbing.config import compose

    run = tmp_path / "run"
    run.mkdir()
    outputs.write_text(run / "config.yaml", OmegaConf.to_yaml(compose(["filter=gaussian", "dynamics=none"])))
    q, _kp, _c, _sk = generate_clip("squat", np.random.default_rng(3), 1.0, seconds=2.0)  # 50 Hz
    noisy = q.copy()
    noisy[:, 6:66] += np.random.default_rng(0).normal(scale=0.05, size=(len(q), 60))
    np.savez(tmp_path / "in.npz", q=noisy)
    res = refine.refine(run, tmp_path / "in.npz", tmp_path / "out", fps=50.0)
    assert res["frames"] == 50 and res["fps"] == 25.0  # 2 s at the row's 25 Hz
    z = np.load(res["npz"])
    assert z["q"].shape == (50, 67) and z["keypoints"].shape == (50, 26, 3)
    assert np.abs(np.diff(z["q"][:, 6:66], 2, 0)).mean() < np.abs(np.diff(z["observation"][:, 6:66], 2, 0)).mean()
    assert res["bvh"].stat().st_size > 1000 and res["png"].stat().st_size > 1000
    # --view: the animation and the page of the output (osdbench view), the input's keypoints as refine saw them
    assert refine.main(str(run), str(tmp_path / "in.npz"), str(tmp_path / "seen"), 50.0, "z", view=True) == 0
    assert (tmp_path / "seen.gif").stat().st_size > 1000 and (tmp_path / "seen.html").stat().st_size > 1000
    assert np.load(tmp_path / "seen.npz")["input_keypoints"].shape == (50, 26, 3)
    np.savez(tmp_path / "short.npz", q=noisy[:8])
    with pytest.raises(DataError, match="at least 10"):
        refine.refine(run, tmp_path / "short.npz", tmp_path / "o2", fps=50.0)
    # --ground: `refined` puts the loop's output's lowest foot point where the grounded input's is (the median
    # over frames), `physics` leaves the heights alone; the two differ by exactly the reported shift (with
    # --feet loop: the planted stage then puts each stance foot on the floor, whichever)
    lifted = noisy.copy()
    lifted[:, 2] += 0.3  # an input 30 cm up: the input grounding takes it down, the output follows
    np.savez(tmp_path / "up.npz", q=lifted)
    a = refine.refine(run, tmp_path / "up.npz", tmp_path / "a", fps=50.0, ground="refined", feet="loop")
    b = refine.refine(run, tmp_path / "up.npz", tmp_path / "b", fps=50.0, ground="physics", feet="loop")
    za = np.load(a["npz"])
    ka, kb = za["keypoints"], np.load(b["npz"])["keypoints"]
    low = lambda k: k[:, [3, 4, 5, 8, 9, 10], 2].min(-1)  # noqa: E731 - the lowest foot point per frame
    assert abs(np.median(low(ka) - low(za["input_keypoints"]))) < 1e-9
    assert np.allclose(ka[..., 2] - kb[..., 2], a["height_shift_m"]) and b["height_shift_m"] == 0.0
    with pytest.raises(ValueError, match="--ground"):
        refine.refine(run, tmp_path / "up.npz", tmp_path / "c", fps=50.0, ground="floor")


def test_refine_keeps_the_persons_bones_through_the_outputs(tmp_path):
    """Joints of a tall person (bones 1.15 x the average) refined by a row without training: the refined
    keypoints keep the input's limb lengths, and the BVH read back by bvhio has them too (the average
    proxy's would be 13 % short)."""
    import bvhio
    from omegaconf import OmegaConf

    from osdbench.plumbing import outputs
    from osdbench.plumbing.config import compose

    run = tmp_path / "run"
    run.mkdir()
    outputs.write_text(run / "config.yaml", OmegaConf.to_yaml(compose(["filter=gaussian", "dynamics=none"])))
    _q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(4), 1.15, seconds=1.0)  # 50 Hz
    np.save(tmp_path / "joints.npy", _h36m_joints(kp))
    res = refine.refine(run, tmp_path / "joints.npy", tmp_path / "out", fps=50.0)
    got = np.load(res["npz"])["keypoints"]
    names = [KEYPOINT_NAMES.index(n) for n in ("l_knee", "l_ankle", "r_elbow", "r_wrist")]
    shank = lambda p: np.linalg.norm(p[:, names[1]] - p[:, names[0]], axis=-1).mean()  # noqa: E731
    forearm = lambda p: np.linalg.norm(p[:, names[3]] - p[:, names[2]], axis=-1).mean()  # noqa: E731
    assert shank(got) == pytest.approx(shank(kp), rel=0.02) and forearm(got) == pytest.approx(forearm(kp), rel=0.03)
    root = bvhio.readAsHierarchy(str(res["bvh"]))
    joints = {j[0].Name: j[0] for j in root.layout()}
    root.loadPose(0)
    knee, ankle = (np.asarray(joints[n].PositionWorld, dtype=float) for n in ("l_knee", "l_ankle"))
    assert np.linalg.norm(ankle - knee) / 100.0 == pytest.approx(shank(kp), rel=0.02)


@pytest.mark.parametrize("fps", [0.0, -25.0, float("nan"), float("inf")])
def test_refine_refuses_a_bad_rate_before_reading_anything(tmp_path, fps):
    with pytest.raises(ValueError, match=r"--fps: .* expected a number > 0"):
        refine.refine(tmp_path / "no-run", tmp_path / "no-input.npz", tmp_path / "out", fps=fps)


def test_refine_checks_the_output_folder_first(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")  # a file where the output folder should be: nothing can be written under it
    from osdbench.plumbing.outputs import OutputError

    with pytest.raises(OutputError, match="file"):
        refine.refine(tmp_path / "no-run", tmp_path / "no-input.npz", blocker / "out", fps=25.0)


def test_refine_units_joints_in_centimetres(tmp_path):
    """Joints in centimetres are refused with the unit they look like; --units cm takes them."""
    _q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(5), 1.0, seconds=0.5)
    joints = _h36m_joints(kp)
    with pytest.raises(DataError, match=r"look like cm: pass --units cm"):
        refine.in_metres(joints * 100.0, "h36m17", "m", "j.npy")
    np.testing.assert_allclose(refine.in_metres(joints * 100.0, "h36m17", "cm", "j.npy"), joints)
    with pytest.raises(DataError, match=r"look like mm: pass --units mm"):
        refine.in_metres(joints * 1000.0, "h36m17", "cm", "j.npy")


def test_refine_treats_implausible_frames_as_missing(capsys):
    from osdbench.core import state
    from osdbench.plumbing.config import root_section

    plaus = state.Plausibility.from_config(root_section("plausibility"))
    q = state.identity_q(6).numpy()
    q[:, 0] = np.arange(6) * 0.1
    q[3, 10] = 1e4  # a joint angle of 10^4 rad
    held, valid = refine.plausible_frames(q, None, plaus, "in.npz")
    assert valid.tolist() == [1, 1, 1, 0, 1, 1] and np.array_equal(held[3], q[2])
    assert "1 of 6 frames are outside the physical ranges (first: frame 3)" in capsys.readouterr().out
    with pytest.raises(DataError, match="no frame is a plausible state"):
        refine.plausible_frames(q[3:4], None, plaus, "in.npz")
