"""``osdbench refine``'s input formats, each by a round trip: a known clip written in the format from its joints'
names (``conventions``), read back (joints within 5 mm before the IK), and its clean ground truth refined by a row
with nothing to train (``filter=none dynamics=none``): the output's scored keypoints within 10 mm of the truth."""

from __future__ import annotations

import re

import numpy as np
import pytest
from omegaconf import OmegaConf

from osdbench.core.skeleton import EVAL_KEYPOINTS, KEYPOINT_NAMES, Skeleton
from osdbench.data.conventions import COCO17_NAMES, SMPL24_NAMES
from osdbench.data.schema import DataError
from osdbench.data.synthetic import generate_clip
from osdbench.jobs import refine
from osdbench.plumbing import outputs
from osdbench.plumbing.config import compose

K = {name: i for i, name in enumerate(KEYPOINT_NAMES)}


@pytest.fixture(scope="module")
def clip():
    """A 1 s walk at 50 Hz: states (T, 67) and keypoints (T, 26, 3) on the average proxy."""
    q, kp, _c, _sk = generate_clip("walk", np.random.default_rng(7), 1.0, seconds=1.0)
    return q, kp


@pytest.fixture(scope="module")
def passthrough(tmp_path_factory):
    """A run folder of a row with nothing to train: the output is the input's states."""
    run = tmp_path_factory.mktemp("run")
    outputs.write_text(run / "config.yaml", OmegaConf.to_yaml(compose(["filter=none", "dynamics=none"])))
    return run


#: where each SMPL joint sits on the proxy, written here from SMPL's joint definitions (its kinematic tree:
#: the joint is the rotation centre of the named bone), independently of ``conventions.OURS_FOR_SMPL``
SMPL_AT = {"pelvis": "root", "left_hip": "l_hip", "right_hip": "r_hip", "spine1": "spine", "left_knee": "l_knee",
           "right_knee": "r_knee", "spine2": "spine", "left_ankle": "l_ankle", "right_ankle": "r_ankle",
           "spine3": "thorax", "left_foot": "l_toe", "right_foot": "r_toe", "neck": "neck",
           "left_collar": "l_neck_base", "right_collar": "r_neck_base", "head": "head",
           "left_shoulder": "l_shoulder", "right_shoulder": "r_shoulder", "left_elbow": "l_elbow",
           "right_elbow": "r_elbow", "left_wrist": "l_wrist", "right_wrist": "r_wrist", "left_hand": "l_hand",
           "right_hand": "r_hand"}
#: COCO's body keypoints on the proxy (its definitions: the joint centres), independently of OURS_FOR_COCO
COCO_AT = {"left_shoulder": "l_shoulder", "right_shoulder": "r_shoulder", "left_elbow": "l_elbow",
           "right_elbow": "r_elbow", "left_wrist": "l_wrist", "right_wrist": "r_wrist", "left_hip": "l_hip",
           "right_hip": "r_hip", "left_knee": "l_knee", "right_knee": "r_knee", "left_ankle": "l_ankle",
           "right_ankle": "r_ankle"}


def smpl24_of(kp: np.ndarray) -> np.ndarray:
    """(T, 24, 3) joints in SMPL's order, each at its place on the proxy (``SMPL_AT``)."""
    assert set(SMPL_AT) == set(SMPL24_NAMES)
    return np.stack([kp[:, K[SMPL_AT[n]]] for n in SMPL24_NAMES], 1)


def coco17_of(kp: np.ndarray) -> np.ndarray:
    """(T, 17, 3) COCO-order keypoints: the limbs at their places (``COCO_AT``), the face around our head
    point (ears either side of it, so their mean -- COCO's head -- is ours)."""
    head = kp[:, K["head"]]
    side = np.array([0.07, 0.0, 0.0])
    face = {"nose": head + [0, 0.1, 0], "left_eye": head + [-0.03, 0.09, 0.02], "right_eye": head + [0.03, 0.09, 0.02],
            "left_ear": head - side, "right_ear": head + side}
    return np.stack([face[n] if n in face else kp[:, K[COCO_AT[n]]] for n in COCO17_NAMES], 1)


def _h36m17_of(kp):
    from osdbench.data.conventions import H36M17_NAMES, OURS_FOR_H36M

    return np.stack([kp[:, K[OURS_FOR_H36M[n]]] for n in H36M17_NAMES], 1)


def _written(tmp_path, fmt, q, kp):
    """The clip written in ``fmt`` (its path)."""
    if fmt == "bvh":
        path = tmp_path / "clip.bvh"
        refine.write_bvh(path, q, Skeleton().offsets, 50.0)
        return path
    path = tmp_path / f"clip_{fmt}.npz"
    np.savez(path, joints3d={"smpl24": smpl24_of, "coco17": coco17_of, "h36m17": _h36m17_of}[fmt](kp))
    return path


@pytest.mark.parametrize("fmt", ["smpl24", "coco17", "h36m17", "bvh"])
def test_each_format_round_trips(tmp_path, clip, passthrough, fmt):
    q, kp = clip
    path = _written(tmp_path, fmt, q, kp)
    seq = refine.read_input(path, "z")
    assert seq.kind == fmt  # found from the file alone
    if fmt == "bvh":  # read back from the BVH's rotations: every joint origin within 5 mm (before the IK), in
        # the frame it was written from (heading included)
        err = np.linalg.norm(seq.values - kp[:, seq.ids], axis=-1)
    else:
        jmap = refine.JOINT_FORMATS[fmt]
        err = np.linalg.norm(jmap(seq.values) - kp[:, jmap.ids], axis=-1)
    assert err.max() < 0.005, err.max()
    # clean ground truth through the whole refine (IK, loop, output, bones kept): back within 10 mm
    res = refine.refine(passthrough, path, tmp_path / f"out_{fmt}", fps=50.0)
    out = np.load(res["npz"])["keypoints"][:, list(EVAL_KEYPOINTS)]
    truth = kp[::2][: len(out), list(EVAL_KEYPOINTS)]  # 50 -> 25 Hz
    mpjpe = np.linalg.norm((out - out[:, :1]) - (truth - truth[:, :1]), axis=-1).mean()  # root-relative
    assert mpjpe < 0.010, (fmt, mpjpe)
    # and where it was: on the same floor (a foot the IK cannot see must not point its toes through the floor
    # and lift the grounded body), at the same place
    mpjpe_g = np.linalg.norm(out - truth, axis=-1).mean()
    assert mpjpe_g < 0.015, (fmt, mpjpe_g)


def test_coco_is_told_from_human36m_by_its_eyes(clip):
    _q, kp = clip
    assert refine.joint_format_of(coco17_of(kp), "x") == "coco17"
    assert refine.joint_format_of(_h36m17_of(kp), "x") == "h36m17"
    assert refine.joint_format_of(smpl24_of(kp), "x") == "smpl24"
    assert refine.joint_format_of(100 * coco17_of(kp), "x") == "coco17"  # centimetres: the rule scales


def test_swapped_legs_in_smpl_order_are_caught(tmp_path, clip, capsys):
    """SMPL's left and right exchanged (a writer that mixed the order up): the IK cannot fit it and refine
    says so (the residual warning names the format and --format)."""
    q, kp = clip
    joints = smpl24_of(kp)
    swap = [SMPL24_NAMES.index(n) for n in ("right_hip", "left_hip", "right_knee", "left_knee")]
    joints[:, [swap[1], swap[0], swap[3], swap[2]]] = joints[:, swap]
    np.savez(tmp_path / "swapped.npz", joints3d=joints)
    refine.to_states(refine.read_input(tmp_path / "swapped.npz", "z"), 50.0, iters=200)
    out = capsys.readouterr().out
    assert "smpl24 joints fit the proxy with a mean residual" in out
    assert "the left and right legs look exchanged" in out  # the cause, by the fits with the sides swapped


def test_bad_format_requests_are_one_line(tmp_path, clip):
    _q, kp = clip
    np.savez(tmp_path / "j.npz", joints3d=smpl24_of(kp))
    with pytest.raises(DataError, match=r"--format coco17 has 17 joints"):
        refine.read_input(tmp_path / "j.npz", "z", "coco17")
    with pytest.raises(ValueError, match="--format must be one of"):
        refine.read_input(tmp_path / "j.npz", "z", "openpose")
    (tmp_path / "x.bvh").write_text("HIERARCHY\nROOT Foo\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition "
                                    "Zposition\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0\n")
    with pytest.raises(DataError, match="x.bvh: field 'HIERARCHY': no known rig"):
        refine.read_input(tmp_path / "x.bvh", "z")


def test_long_joints_are_fitted_in_chunks_with_the_same_result(clip, monkeypatch):
    """A recording longer than one IK chunk: bones from frames spread over it, poses chunk by chunk with
    those bones held -- the same fit, within a millimetre, as one fit over the whole (bounded memory)."""
    from osdbench.data.conventions import H36M17

    _q, kp = clip
    joints = H36M17(_h36m17_of(kp))
    whole, bones_whole, resid_whole = refine.fit_long(joints, H36M17.ids, iters=200, chunk=len(joints))
    parts, bones, resid = refine.fit_long(joints, H36M17.ids, iters=200, chunk=20)
    assert parts.shape == whole.shape
    assert resid < resid_whole + 0.001 and resid < 0.01
    np.testing.assert_allclose(np.exp(bones), np.exp(bones_whole), atol=0.02)  # within 2 % per bone


def test_summary_says_frames_per_second(tmp_path, clip, passthrough, capsys):
    q, _kp = clip
    np.savez(tmp_path / "states.npz", q=q)
    assert refine.main(str(passthrough), str(tmp_path / "states.npz"), str(tmp_path / "o"), 50.0, "z") == 0
    out = capsys.readouterr().out
    assert re.search(r"refined 25 frames \(states input, 25 Hz; \S+; forward and backward; feet planted\) in "
                     r"[\d.]+ s \(\d+ frames/s\)", out)
    assert re.search(r"stance slide mm/frame +[\d.]+ +[\d.]+", out)  # the plausibility, input then output


@pytest.mark.parametrize("fmt", ["smpl24", "coco17", "h36m17", "bvh"])
def test_the_shipped_model_gives_clean_input_back_in_each_format(tmp_path, clip, fmt):
    """The done-when of the shipped model: clean ground truth, refined by ``default`` (no run named), comes back
    within 10 mm root-relative on the scored joints, and within 15 mm of where it was, in every format."""
    q, kp = clip
    res = refine.refine("default", _written(tmp_path, fmt, q, kp), tmp_path / f"out_{fmt}", fps=50.0)
    out = np.load(res["npz"])["keypoints"][:, list(EVAL_KEYPOINTS)]
    truth = kp[::2][: len(out), list(EVAL_KEYPOINTS)]
    mpjpe = np.linalg.norm((out - out[:, :1]) - (truth - truth[:, :1]), axis=-1).mean()
    assert mpjpe < 0.010, (fmt, mpjpe)
    assert np.linalg.norm(out - truth, axis=-1).mean() < 0.015, fmt


def test_a_file_with_left_and_right_exchanged_is_told_from_noisy_joints(clip):
    """refine's residual warning names the cause: Human3.6M joints whose sides were written exchanged fit far
    better swapped back; the same joints as written fit worse swapped."""
    from osdbench.data.conventions import H36M17

    _q, kp = clip
    joints = H36M17.from_keypoints(kp)
    exchanged = joints.copy()
    exchanged[:, [1, 2, 3, 4, 5, 6]] = joints[:, [4, 5, 6, 1, 2, 3]]          # the legs
    exchanged[:, [11, 12, 13, 14, 15, 16]] = joints[:, [14, 15, 16, 11, 12, 13]]  # the arms
    given, swapped, which = refine.sides_swapped(H36M17(exchanged), H36M17.ids)
    assert swapped < 0.6 * given and which == "legs and arms"
    given, swapped, _ = refine.sides_swapped(H36M17(joints), H36M17.ids)
    assert given < swapped
