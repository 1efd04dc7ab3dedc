"""The Human3.6M-average proxy skeleton: keypoints, joints, bone offsets, segment masses and shapes.

Pure data (no Pinocchio, no torch) shared by the Pinocchio character (``character.py``) and the torch
forward kinematics (``kinematics.py``).

Frame: world and rest pose are **z up, y forward, x to the character's right** (metres). The authors'
offsets are given y-up / z-forward / x-left; ``(x, y, z)_authors -> (-x, z, y)_ours`` is a proper rotation.

Keypoint order (26, the authors'): 0 root, 1-5 left hip/knee/ankle/foot/toe, 6-10 right
hip/knee/ankle/foot/toe, 11 spine, 12 thorax, 13 neck (left-arm base), 14-17 left
shoulder/elbow/wrist/hand, 18 neck (right-arm base), 19-22 right shoulder/elbow/wrist/hand, 23 neck,
24 head, 25 head top. Body joints (20, each a Z-X-Y revolute chain, 0-based here): 0-3 left
hip/knee/ankle/foot, 4-7 right, 8 spine, 9 thorax, 10-13 left collar/shoulder/elbow/wrist, 14-17 right,
18 neck, 19 head.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

N_KEYPOINTS = 26
N_JOINTS = 20

KEYPOINT_NAMES = (
    "root",
    "l_hip", "l_knee", "l_ankle", "l_foot", "l_toe",
    "r_hip", "r_knee", "r_ankle", "r_foot", "r_toe",
    "spine", "thorax", "l_neck_base",
    "l_shoulder", "l_elbow", "l_wrist", "l_hand",
    "r_neck_base",
    "r_shoulder", "r_elbow", "r_wrist", "r_hand",
    "neck", "head", "head_top",
)
KEYPOINT_PARENTS = (-1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 9, 0, 11, 12, 13, 14, 15, 16, 12, 18, 19, 20, 21, 12, 23, 24)

JOINT_NAMES = (
    "l_hip", "l_knee", "l_ankle", "l_foot",
    "r_hip", "r_knee", "r_ankle", "r_foot",
    "spine", "thorax",
    "l_collar", "l_shoulder", "l_elbow", "l_wrist",
    "r_collar", "r_shoulder", "r_elbow", "r_wrist",
    "neck", "head",
)
#: keypoint index located at each body joint's origin
JOINT_KEYPOINT = (1, 2, 3, 4, 6, 7, 8, 9, 11, 12, 13, 14, 15, 16, 18, 19, 20, 21, 23, 24)
#: body joint (0-based) that each keypoint's frame moves with; -1 for the root; end sites use the parent's
KEYPOINT_JOINT = tuple(
    JOINT_KEYPOINT.index(k) if k in JOINT_KEYPOINT else -1 for k in range(N_KEYPOINTS)
)
END_SITES = (5, 10, 17, 22, 25)  # toe, toe, hand, hand, head top: fixed frames, no joint

#: the 17 Human3.6M evaluation joints
EVAL_KEYPOINTS = (0, 1, 2, 3, 6, 7, 8, 12, 23, 24, 25, 14, 15, 16, 19, 20, 21)
#: foot contact points (ankle, foot, toe) for the physics metrics and contact forces
CONTACT_KEYPOINTS = ((3, 4, 5), (8, 9, 10))
#: one representative point per foot for the contact-label rule (the "foot" keypoint)
FOOT_KEYPOINTS = (4, 9)

# Bone lengths (metres) of the Human3.6M "common" skeleton, from the authors' code.
DEFAULT_BONE_LENGTHS = {
    "hip_width": 0.12719,   # pelvis -> hip (lateral)
    "thigh": 0.43429,       # hip -> knee
    "shank": 0.44877,       # knee -> ankle
    "foot": 0.15151,        # ankle -> foot (forward)
    "toe": 0.07500,         # foot -> toe (forward)
    "lower_spine": 0.001,   # pelvis -> spine
    "spine": 0.24591,       # spine -> thorax
    "neck_base": 0.24846,   # thorax -> neck / collar base
    "neck": 0.09275,        # neck -> head
    "head": 0.11500,        # head -> head top
    "collar": 0.12488,      # collar -> shoulder (lateral)
    "upper_arm": 0.25976,   # shoulder -> elbow
    "forearm": 0.24554,     # elbow -> wrist
    "hand": 0.07500,        # wrist -> hand
}

_RIGHT, _LEFT = 1.0, -1.0  # x is the character's right


def _bone_offsets(b: dict[str, float]) -> np.ndarray:
    """(26, 3) offset of each keypoint from its parent keypoint in the parent's frame, rest pose."""
    o = np.zeros((N_KEYPOINTS, 3))
    for side, base in ((_LEFT, 1), (_RIGHT, 6)):
        o[base] = (side * b["hip_width"], 0, 0)
        o[base + 1] = (0, 0, -b["thigh"])
        o[base + 2] = (0, 0, -b["shank"])
        o[base + 3] = (0, b["foot"], 0)
        o[base + 4] = (0, b["toe"], 0)
    o[11] = (0, 0, b["lower_spine"])
    o[12] = (0, 0, b["spine"])
    for side, base in ((_LEFT, 13), (_RIGHT, 18)):
        o[base] = (0, 0, b["neck_base"])
        o[base + 1] = (side * b["collar"], 0, 0)
        o[base + 2] = (side * b["upper_arm"], 0, 0)
        o[base + 3] = (side * b["forearm"], 0, 0)
        o[base + 4] = (side * b["hand"], 0, 0)
    o[23] = (0, 0, b["neck_base"])
    o[24] = (0, 0, b["neck"])
    o[25] = (0, 0, b["head"])
    return o


@dataclass(frozen=True)
class Segment:
    """A rigid body moved by one joint (``joint=-1``: the root). Shapes are in the joint frame.

    ``shape``: "box" (size = full extents x, y, z), "cylinder" (size = (radius, length), along ``axis``
    from the joint origin towards ``towards`` keypoint), "sphere" (size = (radius,)).
    """

    name: str
    joint: int
    mass: float
    shape: str
    size: tuple
    center: tuple = (0.0, 0.0, 0.0)


def _segments(b: dict[str, float], o: np.ndarray) -> list[Segment]:
    """Segment masses from the authors' URDF (kg); geometry from docs/design.md, "The proxy character".

    Toes and hands are not in the authors' mass list; they get 0.1 kg each so that M(q) stays positive
    definite (a massless distal body would make its joint rows of M zero). Total: 69.89 kg.
    """
    segs = [Segment("pelvis", -1, 9.35, "box", (2 * b["hip_width"] + 0.06, 0.16, 0.16))]
    for side, jb, kb in (("l", 0, 1), ("r", 4, 6)):
        segs += [
            Segment(f"{side}_thigh", jb, 7.17, "cylinder", (0.06, b["thigh"]), tuple(o[kb + 1] / 2)),
            Segment(f"{side}_shank", jb + 1, 3.25, "cylinder", (0.05, b["shank"]), tuple(o[kb + 2] / 2)),
            Segment(f"{side}_foot", jb + 2, 0.93, "box", (0.08, b["foot"] + 0.03, 0.03), tuple(o[kb + 3] / 2)),
            Segment(f"{side}_toes", jb + 3, 0.10, "box", (0.08, b["toe"], 0.03), tuple(o[kb + 4] / 2)),
        ]
    segs += [
        Segment("lower_spine", 8, 0.10, "cylinder", (0.05, b["spine"]), tuple(o[12] / 2)),
        Segment("chest", 9, 8.94, "box", (0.30, 0.18, b["neck_base"]), tuple(o[23] / 2)),
    ]
    for side, jb, kb in (("l", 10, 13), ("r", 14, 18)):
        segs += [
            Segment(f"{side}_collar", jb, 6.89, "sphere", (0.06,), tuple(o[kb + 1] / 2)),
            Segment(f"{side}_upper_arm", jb + 1, 2.22, "cylinder", (0.045, b["upper_arm"]), tuple(o[kb + 2] / 2)),
            Segment(f"{side}_forearm", jb + 2, 1.27, "cylinder", (0.04, b["forearm"]), tuple(o[kb + 3] / 2)),
            Segment(f"{side}_hand", jb + 3, 0.10, "sphere", (0.04,), tuple(o[kb + 4] / 2)),
        ]
    segs += [
        Segment("neck", 18, 1.00, "cylinder", (0.05, b["neck"]), tuple(o[24] / 2)),
        Segment("head", 19, 6.64, "sphere", (0.08,), tuple(o[25] / 2)),
    ]
    return segs


@dataclass(frozen=True)
class Skeleton:
    """Bone lengths -> rest offsets (26, 3) and segments. ``Skeleton.scaled(1.05)`` for a taller subject."""

    bone_lengths: dict = field(default_factory=lambda: dict(DEFAULT_BONE_LENGTHS))

    def __post_init__(self):
        unknown = set(self.bone_lengths) - set(DEFAULT_BONE_LENGTHS)
        if unknown:
            raise ValueError(f"unknown bone names {sorted(unknown)}; valid: {sorted(DEFAULT_BONE_LENGTHS)}")
        full = dict(DEFAULT_BONE_LENGTHS)
        full.update(self.bone_lengths)
        object.__setattr__(self, "bone_lengths", full)

    @classmethod
    def scaled(cls, scale: float) -> "Skeleton":
        return cls({k: v * scale for k, v in DEFAULT_BONE_LENGTHS.items()})

    def overall_scale(self) -> float:
        """Sum of the bone lengths over the default skeleton's (1.0 for the average body)."""
        return float(sum(self.bone_lengths.values()) / sum(DEFAULT_BONE_LENGTHS.values()))

    @property
    def offsets(self) -> np.ndarray:
        """(26, 3) keypoint offsets from their parent keypoint, parent frame, metres."""
        return _bone_offsets(self.bone_lengths)

    @property
    def segments(self) -> list[Segment]:
        return _segments(self.bone_lengths, self.offsets)

    @property
    def total_mass(self) -> float:
        return float(sum(s.mass for s in self.segments))


#: Human joint ranges (rad) per body joint and Euler axis (z, x, y), used to check generated motion and to
#: bound the retargeting IK. Conventions: +x at hip/shoulder = flexion (limb forward), knee flexion is
#: negative x, +y at the right shoulder lowers the arm from the T-pose (negative for the left), elbow
#: flexion is +z on the right and -z on the left.
JOINT_LIMITS = {
    "l_hip": ((-0.9, 0.9), (-0.6, 2.3), (-0.9, 0.9)),
    "l_knee": ((-0.5, 0.5), (-2.7, 0.1), (-0.4, 0.4)),
    "l_ankle": ((-0.9, 0.9), (-1.0, 1.0), (-0.7, 0.7)),
    "l_foot": ((-0.5, 0.5), (-0.9, 0.9), (-0.5, 0.5)),
    "spine": ((-0.7, 0.7), (-0.9, 0.6), (-0.6, 0.6)),
    "thorax": ((-0.7, 0.7), (-0.9, 0.6), (-0.6, 0.6)),
    "l_collar": ((-0.6, 0.6), (-0.6, 0.6), (-0.6, 0.6)),
    "l_shoulder": ((-1.8, 1.8), (-1.6, 3.0), (-2.6, 1.6)),
    "l_elbow": ((-2.7, 0.2), (-1.8, 1.8), (-0.8, 0.8)),
    "l_wrist": ((-1.3, 1.3), (-1.3, 1.3), (-1.3, 1.3)),
    "neck": ((-1.0, 1.0), (-0.8, 0.8), (-0.6, 0.6)),
    "head": ((-1.0, 1.0), (-0.8, 0.8), (-0.6, 0.6)),
}


def _mirror(lim):
    (z, x, y) = lim
    return ((-z[1], -z[0]), x, (-y[1], -y[0]))


for _n in ("hip", "knee", "ankle", "foot", "collar", "shoulder", "elbow", "wrist"):
    JOINT_LIMITS[f"r_{_n}"] = _mirror(JOINT_LIMITS[f"l_{_n}"])
del _n


def bone_length_shares() -> np.ndarray:
    """(26,) each keypoint's bone length over the average body's summed bone length: a body of per-bone log scales
    l (26,) has the size ``sum(shares * exp(l))`` (1 for the average body, s for every bone scaled by s), the
    number ``osdbench.data.schema.overall_bone_scale`` gives and the observation model's scale ambiguity reads."""
    lengths = np.linalg.norm(Skeleton().offsets, axis=-1)
    return lengths / lengths.sum()
