"""Joint orders and coordinate frames of the real datasets, in one place.

Every loader converts its files to the proxy's world frame (metres, **z up**) and its 26 keypoints
(``osdbench.core.skeleton.KEYPOINT_NAMES``) with the tables and functions of this module; no
other module knows a dataset's joint order or axes.

Joint orders (index: name in the dataset -> our keypoint; "-" = not used)

Human3.6M, 32 joints (the release's names; ``pose/3d*`` of h36m-fetch's ``annot.h5``)::

     0 Hips -> root            11 Spine -> spine          22 L_Wrist_End -
     1 RightUpLeg -> r_hip     12 Spine1 -> thorax        23 LeftWristSite -
     2 RightLeg -> r_knee      13 Neck -> neck            24 RightShoulder -> r_neck_base
     3 RightFoot -> r_ankle    14 Head -> head            25 RightArm -> r_shoulder
     4 RightToeBase -> r_foot  15 HeadSite -> head_top    26 RightForeArm -> r_elbow
     5 RightToeSite -> r_toe   16 LeftShoulder -> l_neck_base  27 RightHand -> r_wrist
     6 LeftUpLeg -> l_hip      17 LeftArm -> l_shoulder   28 RightHandThumb -
     7 LeftLeg -> l_knee       18 LeftForeArm -> l_elbow  29 RightThumbSite -
     8 LeftFoot -> l_ankle     19 LeftHand -> l_wrist     30 R_Wrist_End -
     9 LeftToeBase -> l_foot   20 LeftHandThumb -         31 RightWristSite -
    10 LeftToeSite -> l_toe    21 LeftThumbSite -

Human3.6M, 17 joints = 32-joint indices [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]
(the usual evaluation subset; Fit3D's ``joints3d_25`` starts with the same 17). The names commonly
printed for them ("spine, thorax, neck/nose, head" for 7-10) are one segment off the joints they
are: index 7 is Spine1 (our thorax), 8 Neck (neck), 9 Head (head), 10 HeadSite (head top)::

     0 pelvis -> root    4 l_hip -> l_hip      8 Neck -> neck          12 l_elbow -> l_elbow
     1 r_hip -> r_hip    5 l_knee -> l_knee    9 Head -> head          13 l_wrist -> l_wrist
     2 r_knee -> r_knee  6 l_ankle -> l_ankle  10 HeadSite -> head_top 14 r_shoulder -> r_shoulder
     3 r_ankle -> r_ankle 7 Spine1 -> thorax   11 l_shoulder -> l_shoulder  15 r_elbow, 16 r_wrist

Fit3D, 25 joints: the 17 above, then two points per foot and hand (17-18 right foot, 19-20 left foot,
21-22 left hand, 23-24 right hand, as the imar_vision_datasets_tools limb list attaches them). Which
anatomical points those are is not documented, so they are not used.

COCO, 17 joints (SportsPose)::

     0 nose -          5 left_shoulder -> l_shoulder   11 left_hip -> l_hip
     1 left_eye -      6 right_shoulder -> r_shoulder  12 right_hip -> r_hip
     2 right_eye -     7 left_elbow -> l_elbow         13 left_knee -> l_knee
     3 left_ear -      8 right_elbow -> r_elbow        14 right_knee -> r_knee
     4 right_ear -     9 left_wrist -> l_wrist         15 left_ankle -> l_ankle
                      10 right_wrist -> r_wrist        16 right_ankle -> r_ankle

plus two derived keypoints: root = mean of the hips (as the authors and the SportsPose paper define
the root; on the proxy the pelvis is exactly midway between the hips) and head = mean of the ears.

Frames (x_c: camera coordinates; x_w: the dataset's world)

* Human3.6M: ``metadata.xml`` ``<w0>`` holds per subject x camera three angles (a, b, c) and the
  camera centre C (mm); R = Rx(a) Ry(b) Rz(c) maps world to camera, x_c = R (x_w - C). The authors'
  ``camera_h36m.npy`` (7 subjects x 4 cameras x 15) holds the same angles and t = -R C. The world is
  z up (mm). ``pose/3d`` and ``pose/3d-univ`` are camera coordinates (mm, y down, z = depth).
* Fit3D: ``camera_parameters/<cam>/<action>.json`` ``extrinsics`` {R (3, 3), T (1, 3)},
  x_c = R (x_w - T); ``joints3d_25`` are world coordinates (metres, z up).
* SportsPose: ``calib.pkl`` ``calibration[i]`` {f, c, k, R, T, tpr} in OpenCV form x_c = R x_w + T;
  the world is z **down** (metres): ours = (-x, y, -z) (a rotation by pi about y, as the authors).
  The right view is shown rotated (``numtimesrot90clockwise``): a video rotated n x 90 degrees
  clockwise has the camera frame x' = Rz(90 deg)^n x_c (x' = -y, y' = x for n = 1).
* TRACE (SMPL, camera frame): ``cam_trans`` is the pelvis in camera coordinates (ROMP's
  ``root_align``); SMPL's body frame is x left, y up, z forward -> ours x right, y forward, z up.
"""

from __future__ import annotations

import numpy as np

from osdbench.core.skeleton import KEYPOINT_NAMES

OURS = {name: i for i, name in enumerate(KEYPOINT_NAMES)}

H36M32_NAMES = (
    "Hips", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "RightToeSite",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToeSite",
    "Spine", "Spine1", "Neck", "Head", "HeadSite",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandThumb", "LeftThumbSite", "L_Wrist_End",
    "LeftWristSite",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandThumb", "RightThumbSite", "R_Wrist_End",
    "RightWristSite",
)
#: our keypoint for each Human3.6M joint name that we use
OURS_FOR_H36M = {
    "Hips": "root", "RightUpLeg": "r_hip", "RightLeg": "r_knee", "RightFoot": "r_ankle",
    "RightToeBase": "r_foot", "RightToeSite": "r_toe", "LeftUpLeg": "l_hip", "LeftLeg": "l_knee",
    "LeftFoot": "l_ankle", "LeftToeBase": "l_foot", "LeftToeSite": "l_toe", "Spine": "spine", "Spine1": "thorax",
    "Neck": "neck", "Head": "head", "HeadSite": "head_top", "LeftShoulder": "l_neck_base",
    "LeftArm": "l_shoulder", "LeftForeArm": "l_elbow", "LeftHand": "l_wrist", "RightShoulder": "r_neck_base",
    "RightArm": "r_shoulder", "RightForeArm": "r_elbow", "RightHand": "r_wrist",
}
#: the 17-joint subset as indices into the 32 joints
H36M17_FROM_32 = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
H36M17_NAMES = tuple(H36M32_NAMES[i] for i in H36M17_FROM_32)
FIT3D25_NAMES = H36M17_NAMES + ("right_foot_point_1", "right_foot_point_2", "left_foot_point_1",
                                "left_foot_point_2", "left_hand_point_1", "left_hand_point_2",
                                "right_hand_point_1", "right_hand_point_2")
COCO17_NAMES = ("nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder", "right_shoulder",
                "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip", "right_hip", "left_knee",
                "right_knee", "left_ankle", "right_ankle")
OURS_FOR_COCO = {
    "left_shoulder": "l_shoulder", "right_shoulder": "r_shoulder", "left_elbow": "l_elbow",
    "right_elbow": "r_elbow", "left_wrist": "l_wrist", "right_wrist": "r_wrist", "left_hip": "l_hip",
    "right_hip": "r_hip", "left_knee": "l_knee", "right_knee": "r_knee", "left_ankle": "l_ankle",
    "right_ankle": "r_ankle",
}
#: SMPL's 24 body joints (``smplx``'s first 24 outputs; WHAM, TRAM, GVHMR, 4D-Humans, SMPLer-X regress these)
SMPL24_NAMES = ("pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2", "left_ankle",
                "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar", "right_collar", "head",
                "left_shoulder", "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist",
                "left_hand", "right_hand")
#: the SMPL joints nearest to our keypoints by anatomy: the chain's joints; the upper chest, the neck's base and
#: the head for thorax / neck / head. Not used: spine1-2 (no keypoint between pelvis and chest at their
#: heights), the collars, and the feet and hands (SMPL's foot joint is the toe base, ~8 cm below and ahead of the
#: proxy's level foot points, as the CMU rigs' toes: see OURS_FOR_CMU_RIG)
OURS_FOR_SMPL = {
    "pelvis": "root", "left_hip": "l_hip", "right_hip": "r_hip", "left_knee": "l_knee", "right_knee": "r_knee",
    "left_ankle": "l_ankle", "right_ankle": "r_ankle", "spine3": "thorax", "neck": "neck", "head": "head",
    "left_shoulder": "l_shoulder", "right_shoulder": "r_shoulder", "left_elbow": "l_elbow",
    "right_elbow": "r_elbow", "left_wrist": "l_wrist", "right_wrist": "r_wrist",
}
#: CMU motion capture rigs (``osdbench/data/mocap_files.py``): joint name in the file -> our keypoint.
#: Hahne's BVH releases (31 joints): MotionBuilder naming (``cmu_mb2010``) and 3dsMax naming; Hahne's Daz
#: release (``hip/abdomen/chest``, no toes); Reallusion's Character Creator rig (``CC_Base_*``, iClone) and
#: NVIDIA's 15-body AMP humanoid. The neck and head points are the joints nearest in height to CMU's
#: upperneck (~2 cm above the shoulders) and head (~10 cm); the Daz and CC rigs have no joint near the
#: thorax point (7 cm below the shoulders: their chest / Spine02 sit 18-22 cm below), so thorax is not used.
#: Toe joints are not used either: the proxy's foot and toe points lie level with its ankle, while a rig's toe
#: joint sits ~8 cm below its ankle, so fitting both tilts the foot and sinks the ankle into the floor (131_01:
#: 41 mm below); the feet come from the ankles and the foot terms of the fit (ik.FeetTerms), as for COCO.
OURS_FOR_CMU_RIG = {
    "hahne_mb2010": {"Hips": "root", "LeftUpLeg": "l_hip", "LeftLeg": "l_knee", "LeftFoot": "l_ankle",
                     "RightUpLeg": "r_hip", "RightLeg": "r_knee", "RightFoot": "r_ankle",
                     "Spine1": "thorax", "Neck1": "neck", "Head": "head",
                     "LeftArm": "l_shoulder", "LeftForeArm": "l_elbow", "LeftHand": "l_wrist",
                     "RightArm": "r_shoulder", "RightForeArm": "r_elbow", "RightHand": "r_wrist"},
    "hahne_3dsmax": {"Hips": "root", "LeftHip": "l_hip", "LeftKnee": "l_knee", "LeftAnkle": "l_ankle",
                     "RightHip": "r_hip", "RightKnee": "r_knee", "RightAnkle": "r_ankle",
                     "Chest2": "thorax", "Neck": "neck", "Head": "head",
                     "LeftShoulder": "l_shoulder", "LeftElbow": "l_elbow", "LeftWrist": "l_wrist",
                     "RightShoulder": "r_shoulder", "RightElbow": "r_elbow", "RightWrist": "r_wrist"},
    "daz": {"hip": "root", "lThigh": "l_hip", "lShin": "l_knee", "lFoot": "l_ankle", "rThigh": "r_hip",
            "rShin": "r_knee", "rFoot": "r_ankle", "neck": "neck", "head": "head", "lShldr": "l_shoulder",
            "lForeArm": "l_elbow", "lHand": "l_wrist", "rShldr": "r_shoulder", "rForeArm": "r_elbow",
            "rHand": "r_wrist"},
    "iclone": {"CC_Base_Hip": "root", "CC_Base_L_Thigh": "l_hip", "CC_Base_L_Calf": "l_knee",
               "CC_Base_L_Foot": "l_ankle", "CC_Base_R_Thigh": "r_hip", "CC_Base_R_Calf": "r_knee",
               "CC_Base_R_Foot": "r_ankle", "CC_Base_NeckTwist01": "neck", "CC_Base_Head": "head",
               "CC_Base_L_Upperarm": "l_shoulder",
               "CC_Base_L_Forearm": "l_elbow", "CC_Base_L_Hand": "l_wrist", "CC_Base_R_Upperarm": "r_shoulder",
               "CC_Base_R_Forearm": "r_elbow", "CC_Base_R_Hand": "r_wrist"},
    "amp": {"pelvis": "root", "left_thigh": "l_hip", "left_shin": "l_knee", "left_foot": "l_ankle",
            "right_thigh": "r_hip", "right_shin": "r_knee", "right_foot": "r_ankle", "torso": "thorax",
            "head": "neck", "left_upper_arm": "l_shoulder", "left_lower_arm": "l_elbow", "left_hand": "l_wrist",
            "right_upper_arm": "r_shoulder", "right_lower_arm": "r_elbow", "right_hand": "r_wrist"},
    # osdbench's own BVH (``osdbench refine``'s OUTPUT.bvh): the proxy's keypoint names, every joint origin
    "osdbench": {name: name for name in ("root", "l_hip", "l_knee", "l_ankle", "l_foot", "r_hip", "r_knee",
                                          "r_ankle", "r_foot", "spine", "thorax", "l_neck_base", "l_shoulder",
                                          "l_elbow", "l_wrist", "r_neck_base", "r_shoulder", "r_elbow", "r_wrist",
                                          "neck", "head")},
}
#: derived keypoints: our keypoint = mean of these dataset joints
COCO_DERIVED = {"root": ("left_hip", "right_hip"), "head": ("left_ear", "right_ear")}


class JointMap:
    """A dataset's joint order -> our keypoints.

    ``ids``: our keypoint indices the dataset measures (sorted); ``__call__`` turns (T, J, 3) dataset
    joints into (T, len(ids), 3) in that order (means for derived keypoints).
    """

    def __init__(self, names: tuple[str, ...], ours_for: dict[str, str],
                 derived: dict[str, tuple[str, ...]] | None = None):
        self.names = names
        self.n_joints = len(names)
        sources: dict[int, list[int]] = {}
        for j, name in enumerate(names):
            if name in ours_for:
                sources[OURS[ours_for[name]]] = [j]
        for ours, parts in (derived or {}).items():
            sources[OURS[ours]] = [names.index(p) for p in parts]
        self.ids = sorted(sources)
        self.sources = [sources[k] for k in self.ids]

    def __call__(self, joints: np.ndarray) -> np.ndarray:
        return np.stack([joints[:, src].mean(1) for src in self.sources], 1)

    def from_keypoints(self, keypoints: np.ndarray) -> np.ndarray:
        """The inverse of ``__call__``: our keypoints (T, 26, 3) -> (T, J, 3) in the dataset's own joint order
        (what its files hold), for maps whose every joint is one of our keypoints (no derived joints)."""
        ours = {src[0]: k for k, src in zip(self.ids, self.sources) if len(src) == 1}
        if len(ours) != self.n_joints:
            missing = [n for j, n in enumerate(self.names) if j not in ours]
            raise ValueError(f"joints {', '.join(missing)} are not our keypoints: no inverse map")
        return keypoints[:, [ours[j] for j in range(self.n_joints)]]

    def source_of(self, keypoint: str) -> list[str]:
        """Dataset joint names feeding our keypoint ``keypoint`` ([] if not measured)."""
        k = OURS[keypoint]
        return [self.names[j] for j in self.sources[self.ids.index(k)]] if k in self.ids else []


H36M32 = JointMap(H36M32_NAMES, OURS_FOR_H36M)
H36M17 = JointMap(H36M17_NAMES, OURS_FOR_H36M)
FIT3D25 = JointMap(FIT3D25_NAMES, OURS_FOR_H36M)
COCO17 = JointMap(COCO17_NAMES, OURS_FOR_COCO, COCO_DERIVED)
SMPL24 = JointMap(SMPL24_NAMES, OURS_FOR_SMPL)


# =========================================================================================
# frames
# =========================================================================================
def axis_rotation(axis: str, angle: float | np.ndarray) -> np.ndarray:
    """Rotation matrix about x, y or z by ``angle`` (radians)."""
    c, s = np.cos(angle), np.sin(angle)
    i = "xyz".index(axis)
    r = np.eye(3)
    a, b = [k for k in range(3) if k != i]
    r[a, a], r[a, b], r[b, a], r[b, b] = c, -s, s, c
    return r


def h36m_rotation(angles) -> np.ndarray:
    """Human3.6M camera angles (a, b, c) -> R = Rx(a) Ry(b) Rz(c), world -> camera."""
    a, b, c = (float(v) for v in angles)
    return axis_rotation("x", a) @ axis_rotation("y", b) @ axis_rotation("z", c)


#: dataset world's up axis -> rotation into ours (z up); "-z" is SportsPose's z-down world
UP_TO_OURS = {
    "z": np.eye(3),
    "y": np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]),   # (x, y_up, z) -> (x, -z, y)
    "-z": np.diag([-1.0, 1.0, -1.0]),                          # (x, y, z_down) -> (-x, y, -z)
    "-y": np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]),  # (x, y_down, z) -> (x, z, -y): an image camera
    "x": np.array([[0, 1.0, 0], [0, 0, 1.0], [1.0, 0, 0]]),    # (x_up, y, z) -> (y, z, x)
    "-x": np.array([[0, -1.0, 0], [0, 0, 1.0], [-1.0, 0, 0]]),  # (x_down, y, z) -> (-y, z, -x)
}


def up_rotation(up: str, option: str = "dataset.up_axis") -> np.ndarray:
    if up not in UP_TO_OURS:
        raise ValueError(f"{option} must be one of {', '.join(sorted(UP_TO_OURS))}, got {up!r}")
    return UP_TO_OURS[up]


def image_rotation(n_clockwise: int) -> np.ndarray:
    """Camera frame of an image rotated n x 90 degrees clockwise: x' = R x_c (x' = -y, y' = x per turn)."""
    return np.linalg.matrix_power(axis_rotation("z", np.pi / 2).round(12), int(n_clockwise) % 4)


class Camera:
    """A calibrated camera in a dataset's world: x_c = R (x_w - centre); ``to_ours`` maps the dataset's
    world into ours (z up, metres). Points are (..., 3) metres."""

    def __init__(self, r_world_to_cam: np.ndarray, centre: np.ndarray, to_ours: np.ndarray = np.eye(3)):
        self.r = np.asarray(r_world_to_cam, dtype=np.float64).reshape(3, 3)
        self.centre = np.asarray(centre, dtype=np.float64).reshape(3)
        self.to_ours = np.asarray(to_ours, dtype=np.float64)

    @classmethod
    def from_opencv(cls, r: np.ndarray, t: np.ndarray, to_ours: np.ndarray = np.eye(3)) -> Camera:
        """x_c = R x_w + t (t in metres)."""
        r = np.asarray(r, dtype=np.float64).reshape(3, 3)
        return cls(r, -r.T @ np.asarray(t, dtype=np.float64).reshape(3), to_ours)

    def to_world(self, x_cam: np.ndarray) -> np.ndarray:
        """Camera coordinates -> our world."""
        return (x_cam @ self.r + self.centre) @ self.to_ours.T

    def to_camera(self, x_ours: np.ndarray) -> np.ndarray:
        """Our world -> camera coordinates (the inverse of :meth:`to_world`)."""
        return (x_ours @ self.to_ours - self.centre) @ self.r.T

    @property
    def rotation_to_ours(self) -> np.ndarray:
        """Rotation taking camera-frame directions into our world."""
        return self.to_ours @ self.r.T

    def rotated_image(self, n_clockwise: int) -> Camera:
        """The camera of the same view rotated n x 90 degrees clockwise (what a video shows upright)."""
        return Camera(image_rotation(n_clockwise) @ self.r, self.centre, self.to_ours)
