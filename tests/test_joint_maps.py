"""The joint maps against the formats' own definitions, written here by meaning (side and body part), not
copied from ``osdbench/data/conventions.py``: a swapped pair in a map fails."""

from __future__ import annotations

import numpy as np
import pytest

from osdbench.core.skeleton import EVAL_KEYPOINTS, KEYPOINT_NAMES
from osdbench.data import conventions as cv

#: COCO's 17 keypoints in the order of the COCO keypoint annotation format
COCO = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder", "left_elbow",
        "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee", "right_knee",
        "left_ankle", "right_ankle")
#: Human3.6M's 32 joints by their names in the dataset's skeleton, with the body part each one is
H36M_PART = {"Hips": "root", "RightUpLeg": "r_hip", "RightLeg": "r_knee", "RightFoot": "r_ankle",
             "LeftUpLeg": "l_hip", "LeftLeg": "l_knee", "LeftFoot": "l_ankle", "LeftArm": "l_shoulder",
             "LeftForeArm": "l_elbow", "LeftHand": "l_wrist", "RightArm": "r_shoulder", "RightForeArm": "r_elbow",
             "RightHand": "r_wrist", "Head": "head"}
#: the authors' 17 evaluation joints, by name (their evaluation list: root, left leg, right leg, thorax, neck,
#: head, head top, left arm, right arm)
EVAL_NAMES = ("root", "l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle", "thorax", "neck", "head",
              "head_top", "l_shoulder", "l_elbow", "l_wrist", "r_shoulder", "r_elbow", "r_wrist")


def _coco_as_ours(name: str) -> str | None:
    side, _, part = name.partition("_")
    if part in ("shoulder", "elbow", "wrist", "hip", "knee", "ankle"):
        return f"{side[0]}_{part}"
    return None


def _mapped(joint_map: cv.JointMap, n_joints: int) -> dict[str, str]:
    """Which dataset joint lands on which of our keypoints, found by pushing a one-hot joint through the map."""
    out = {}
    for j in range(n_joints):
        x = np.zeros((1, n_joints, 3))
        x[0, j] = 1.0
        y = joint_map(x)[0, :, 0]
        for slot in np.flatnonzero(y == 1.0):  # this joint alone feeds that keypoint
            out[joint_map.names[j]] = KEYPOINT_NAMES[joint_map.ids[slot]]
    return out


def test_coco_joints_land_on_the_keypoint_of_the_same_side_and_part():
    assert cv.COCO17.names == COCO
    got = _mapped(cv.COCO17, len(COCO))
    want = {n: _coco_as_ours(n) for n in COCO if _coco_as_ours(n)}
    assert got == want


@pytest.mark.parametrize("joint_map", [cv.H36M32, cv.H36M17, cv.FIT3D25], ids=["h36m32", "h36m17", "fit3d25"])
def test_h36m_joints_land_on_the_keypoint_of_the_same_side_and_part(joint_map):
    got = _mapped(joint_map, joint_map.n_joints)
    for name, part in H36M_PART.items():
        if name in joint_map.names:
            assert got[name] == part, name


def test_evaluation_joints_are_the_authors_list_by_name():
    assert tuple(KEYPOINT_NAMES[k] for k in EVAL_KEYPOINTS) == EVAL_NAMES


def test_from_keypoints_writes_the_dataset_order_and_inverts_the_map():
    """Human3.6M's files list the right hip second (index 1), the left hip fifth (4): our keypoints written by
    ``from_keypoints`` must put r_hip there, and reading them back gives our keypoints at ``ids``."""
    import numpy as np

    from osdbench.core.skeleton import KEYPOINT_NAMES
    from osdbench.data.conventions import COCO17, H36M17

    kp = np.random.default_rng(0).normal(size=(4, len(KEYPOINT_NAMES), 3))
    joints = H36M17.from_keypoints(kp)
    assert joints.shape == (4, 17, 3)
    assert np.array_equal(joints[:, 1], kp[:, KEYPOINT_NAMES.index("r_hip")])
    assert np.array_equal(joints[:, 4], kp[:, KEYPOINT_NAMES.index("l_hip")])
    assert np.array_equal(H36M17(joints), kp[:, H36M17.ids])
    try:
        COCO17.from_keypoints(kp)  # its nose and eyes are none of our keypoints
    except ValueError as e:
        assert "nose" in str(e)
    else:
        raise AssertionError("COCO17 has joints that are not our keypoints")
