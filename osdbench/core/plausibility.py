"""How physically plausible a motion looks, from its keypoints alone: what a practitioner checks before using
an estimator's output (feet that slide or sink or float, jitter, bones that change length).

Every function takes keypoints (T, 26, 3) in metres (z up, the floor at z = 0) and, where it needs one, a stance
label per foot (T, 2) (1: that foot is down; left then right), and returns one number in mm (mm/frame,
mm/frame^2):

* :func:`stance_slide` -- horizontal movement of a planted foot between consecutive stance frames;
* :func:`penetration` -- depth of the lowest foot point under the floor, over all frames (0 above it);
* :func:`stance_float` -- height of a planted foot's lowest point above the floor (0 on or under it);
* :func:`jitter` -- acceleration: the norm of every keypoint's second difference over frames;
* :func:`bone_spread` -- how much the bones' lengths change over the recording (std over frames, mean over bones).

:func:`summary` gives all five, as ``osdbench refine`` prints them before and after.
"""

from __future__ import annotations

import numpy as np

from osdbench.core.skeleton import CONTACT_KEYPOINTS, KEYPOINT_PARENTS

#: the three contact points (ankle, foot, toe) of each foot, left then right: (2, 3) keypoint indices
SOLE = np.array(CONTACT_KEYPOINTS)
SUMMARY_KEYS = ("stance_slide_mm", "penetration_mm", "stance_float_mm", "jitter_mm", "bone_spread_mm")


def stance_slide(keypoints: np.ndarray, stance: np.ndarray) -> float:
    """Mean horizontal displacement (mm/frame) of a foot's contact points from frame t-1 to t over every (t,
    foot) with the foot down at both frames; 0 when no foot stays down two frames."""
    sole = keypoints[:, SOLE, :2]  # (T, 2, 3, 2)
    step = np.linalg.norm(np.diff(sole, axis=0), axis=-1).mean(-1)  # (T-1, 2): mean over the foot's points
    both = (stance[1:] > 0.5) & (stance[:-1] > 0.5)
    return float(1000 * step[both].mean()) if both.any() else 0.0


def _lowest(keypoints: np.ndarray) -> np.ndarray:
    """(T, 2) height of each foot's lowest contact point."""
    return keypoints[:, SOLE, 2].min(-1)


def penetration(keypoints: np.ndarray) -> float:
    """Mean over frames of how far (mm) the lowest foot point is under the floor (0 where it is above)."""
    return float(1000 * np.maximum(0.0, -_lowest(keypoints).min(-1)).mean())


def stance_float(keypoints: np.ndarray, stance: np.ndarray) -> float:
    """Mean height (mm) above the floor of a planted foot's lowest point, over the stance foot-frames (0 on or
    under the floor; :func:`penetration` counts that)."""
    down = stance > 0.5
    return float(1000 * np.maximum(0.0, _lowest(keypoints)[down]).mean()) if down.any() else 0.0


def jitter(keypoints: np.ndarray) -> float:
    """Mean norm (mm/frame^2) of the keypoints' second difference over frames (the benchmark's Accel of the
    motion itself, no ground truth)."""
    if len(keypoints) < 3:
        return 0.0
    return float(1000 * np.linalg.norm(keypoints[2:] - 2 * keypoints[1:-1] + keypoints[:-2], axis=-1).mean())


def bone_spread(keypoints: np.ndarray) -> float:
    """Mean over bones of the standard deviation (mm) of the bone's length over frames: 0 for a rigid
    skeleton, the estimator's own inconsistency for joints regressed frame by frame."""
    child = np.arange(1, keypoints.shape[1])
    parent = np.array(KEYPOINT_PARENTS)[child]
    lengths = np.linalg.norm(keypoints[:, child] - keypoints[:, parent], axis=-1)  # (T, 25)
    return float(1000 * lengths.std(0).mean())


def summary(keypoints: np.ndarray, stance: np.ndarray) -> dict[str, float]:
    """The five measures (:data:`SUMMARY_KEYS`), rounded to 0.1 mm."""
    values = (stance_slide(keypoints, stance), penetration(keypoints), stance_float(keypoints, stance),
              jitter(keypoints), bone_spread(keypoints))
    return {k: round(v, 1) for k, v in zip(SUMMARY_KEYS, values)}
