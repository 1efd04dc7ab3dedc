"""Foot contact labels by the paper's rule (appendix D), and where the floor under a recording is."""

from __future__ import annotations

import numpy as np

from osdbench.core.metrics import FOOT_POINTS
from osdbench.core.skeleton import FOOT_KEYPOINTS


def ground_height(keypoints: np.ndarray) -> float:
    """The floor under a recording (T, 26, 3): the 5th percentile over frames of its lowest foot point (the
    rule the CMU asset and ``osdbench refine`` ground their sequences by)."""
    return float(np.percentile(np.asarray(keypoints)[:, FOOT_POINTS, 2].min(-1), 5))


def foot_height_offset(keypoints: np.ndarray, reference: np.ndarray) -> float:
    """How far the feet of ``keypoints`` (T, 26, 3) sit above those of ``reference`` (T, 26, 3): the median over
    frames of the difference of the two lowest foot points. A few frames of ``keypoints`` with a foot through
    the floor move it by nothing (the 5th percentile of :func:`ground_height` moves by their depth once they
    are 5 % of the frames)."""
    low = lambda k: np.asarray(k)[:, FOOT_POINTS, 2].min(-1)  # noqa: E731 - the lowest foot point per frame
    return float(np.median(low(keypoints) - low(reference)))


def contact_labels(keypoints: np.ndarray, max_height: float = 0.10, max_move: float = 0.02,
                   ground: float = 0.0) -> np.ndarray:
    """Contacts (T, 2) for keypoints (T, 26, 3) (metres, z up, ground at ``ground``).

    A foot (its ``foot`` keypoint, left then right) is in contact when it is within ``max_height`` above
    the ground and has moved less than ``max_move`` since the previous frame (the first frame is compared
    with the second). The thresholds are per frame: apply at the rate the labels are used (25 Hz).
    """
    keypoints = np.asarray(keypoints, dtype=np.float64)
    feet = keypoints[:, list(FOOT_KEYPOINTS)]  # (T, 2, 3)
    height = feet[..., 2] - ground
    move = np.linalg.norm(np.diff(feet, axis=0), axis=-1)  # (T-1, 2)
    move = np.concatenate([move[:1], move], axis=0)
    return ((height <= max_height) & (move < max_move)).astype(np.float64)
