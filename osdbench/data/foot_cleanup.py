"""Planted feet as ``osdbench refine``'s last stage: a foot that is down stays where it landed, on the floor.

The loop's physics pushes a stance foot toward the ground but does not hold it (issue 58: its feet slide
about as much as its input's). :func:`plant_refined` takes the refined poses and the stance of each foot
(:func:`stance_of`: the paper's contact rule on the refined keypoints smoothed over :data:`STANCE_SIGMA` frames)
and pins each stance's foot: its three contact points (ankle, foot, toe) keep one horizontal place for the
whole stance (their mean over it), the lowest of them on the floor, the foot's own tilt kept. A short IK
(:func:`osdbench.data.ik.fit_clip`, started from the refined poses, bones held) then moves the body to those
feet with every other keypoint held at the refined one smoothed over :data:`PLANTED_SIGMA` frames: hips, knees
and ankles take up the difference. Each pin is blended in and out over ``ramp`` frames at the stance's ends, so
a foot lifts off without a jump. :func:`stance_from_probabilities` reads a stance from the loop's contact
probabilities instead (measured against the rule in docs/refine.md, and not the default: the shipped model's
contact head agrees with the true stance on 77 % of validation frames, the rule on 94 %).

    q_planted = plant_feet(q, log_scale, stance)        # (T, 67), (26,) or None, (T, 2) -> (T, 67)
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_closing, binary_opening

from osdbench.core.plausibility import SOLE

#: the pinned points' weight in the IK against every other keypoint's 1 (a planted foot wins)
PIN_WEIGHT = 20.0
#: :func:`stance_of` applies the paper's contact rule (10 cm, 2 cm/frame) to keypoints smoothed over this many
#: frames (sigma): on the loop's unsmoothed output it finds 26-64 % of the true stance frames of validation
#: clips (per-frame estimator noise), 93-95 % once smoothed (the issue-56 note)
STANCE_SIGMA = 2.0
#: :func:`plant_refined` holds every keypoint but the pinned ones at the refined one smoothed by this sigma
PLANTED_SIGMA = 1.0


def stance_from_probabilities(rho: np.ndarray, threshold: float = 0.5, min_frames: int = 2,
                              max_gap: int = 1) -> np.ndarray:
    """Stance (T, 2) in {0, 1} from contact probabilities rho (T, 2): above ``threshold``, gaps of up to
    ``max_gap`` frames closed, stances shorter than ``min_frames`` dropped."""
    down = np.asarray(rho) > threshold
    out = np.zeros(down.shape, dtype=np.float64)
    for f in range(down.shape[1]):
        d = down[:, f]
        if max_gap > 0:
            d = binary_closing(np.pad(d, max_gap), np.ones(max_gap + 1, bool))[max_gap:-max_gap]
        if min_frames > 1:
            d = binary_opening(d, np.ones(min_frames, bool))
        out[:, f] = d
    return out


def segments(down: np.ndarray) -> list[tuple[int, int]]:
    """[(start, stop)) of every run of True in ``down`` (T,)."""
    edges = np.flatnonzero(np.diff(np.r_[0, down.astype(np.int8), 0]))
    return list(zip(edges[::2], edges[1::2]))


def pinned_targets(keypoints: np.ndarray, stance: np.ndarray, ramp: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(targets (T, 26, 3), pin weights (T, 26)) for keypoints (T, 26, 3) and stance (T, 2): every keypoint's
    target is where it is, except a stance foot's contact points, which go to their stance's mean horizontal
    place with the lowest of them on the floor (z = 0, the foot's tilt kept), blended over ``ramp`` frames at
    each end (weight ramping 0 -> 1 -> 0, times :data:`PIN_WEIGHT`; 1 for every unpinned target)."""
    targets = keypoints.copy()
    weights = np.ones(keypoints.shape[:2])
    for foot, points in enumerate(SOLE):
        for lo, hi in segments(stance[:, foot] > 0.5):
            sole = keypoints[lo:hi, points]                                     # (n, 3, 3)
            place = sole[..., :2].mean(0)                                       # (3, 2): one place per point
            grounded = sole[..., 2] - sole[..., 2].min(-1, keepdims=True)       # (n, 3): lowest point at z = 0
            n = hi - lo
            t = np.arange(n)
            blend = np.clip(np.minimum(t + 1, n - t) / max(1, ramp), 0.0, 1.0)[:, None, None]  # (n, 1, 1)
            pinned = np.concatenate([np.broadcast_to(place, (n, 3, 2)), grounded[..., None]], -1)
            targets[lo:hi, points] = (1 - blend) * sole + blend * pinned
            weights[lo:hi, points] = 1.0 + (PIN_WEIGHT - 1.0) * blend[..., 0]
    return targets, weights


#: the IK's steps and learning rate (chosen on 6 validation clips, per-frame noise: 60 at 0.02 scored as 120 at
#: 0.01 in half the time -- MPJPE 18.5 against 18.8, stance slide 5.0 against 4.5 mm/frame -- and 40 at 0.03
#: let the feet slide again, 8.5)
PLANT_STEPS, PLANT_LR = 60, 0.02


def plant_feet(q: np.ndarray, log_scale: np.ndarray | None, stance: np.ndarray, iters: int = PLANT_STEPS,
               ramp: int = 3, lr: float = PLANT_LR, smooth_sigma: float = 0.0) -> np.ndarray:
    """Poses q (T, 67) with each stance foot (stance (T, 2)) pinned (:func:`pinned_targets`) by a short IK
    from q itself on the bones ``log_scale`` (26,) (None: the average proxy's), every other keypoint held
    (at its position smoothed over frames by a Gaussian of ``smooth_sigma`` frames; 0: as it is)."""
    from osdbench.core.skeleton import N_KEYPOINTS
    from osdbench.data.ik import fit_clip, keypoints_of

    if not np.any(stance > 0.5) and smooth_sigma <= 0:
        return q
    bones = np.zeros(N_KEYPOINTS) if log_scale is None else np.asarray(log_scale, dtype=np.float64)
    keypoints = keypoints_of(q, bones)
    if smooth_sigma > 0:
        from scipy.ndimage import gaussian_filter1d

        keypoints = gaussian_filter1d(keypoints, smooth_sigma, axis=0, mode="nearest")
    targets, weights = pinned_targets(keypoints, stance, ramp)
    planted, *_ = fit_clip(targets, list(range(N_KEYPOINTS)), iters=iters, lr=lr, log_scale=bones, start_q=q,
                           weights=weights)
    return planted


def stance_of(keypoints: np.ndarray) -> np.ndarray:
    """Stance (T, 2) of keypoints (T, 26, 3) (floor at z = 0): the paper's contact rule
    (:func:`osdbench.data.contacts.contact_labels`) on them smoothed over :data:`STANCE_SIGMA` frames."""
    from scipy.ndimage import gaussian_filter1d

    from osdbench.data.contacts import contact_labels

    return contact_labels(gaussian_filter1d(keypoints, STANCE_SIGMA, axis=0, mode="nearest"))


def plausibility_of(keypoints: np.ndarray) -> dict[str, float]:
    """:func:`osdbench.core.plausibility.summary` of keypoints (T, 26, 3) with the stance of :func:`stance_of`
    (the same rule for an input and its output)."""
    from osdbench.core.plausibility import summary

    return summary(keypoints, stance_of(keypoints))


def plant_refined(q: np.ndarray, bones: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(poses (T, 67), keypoints (T, 26, 3)) of refined poses q on bone offsets ``bones`` (26, 3) with each
    stance foot (:func:`stance_of`) pinned where it landed and the rest smoothed (:func:`plant_feet`,
    ``smooth_sigma`` :data:`PLANTED_SIGMA`)."""
    from osdbench.data.ik import keypoints_of

    log_scale = bone_log_scales(bones)
    q = plant_feet(q, log_scale, stance_of(keypoints_of(q, log_scale)), smooth_sigma=PLANTED_SIGMA)
    return q, keypoints_of(q, log_scale)


def bone_log_scales(bones: np.ndarray) -> np.ndarray:
    """(26,) log of each bone offset's length over the average proxy's (0 for the root): what the IK's
    ``log_scale`` means, for bone offsets ``bones`` (26, 3) that are the proxy's scaled per bone."""
    from osdbench.core.skeleton import Skeleton

    base = np.linalg.norm(Skeleton().offsets, axis=-1)
    length = np.linalg.norm(np.asarray(bones, dtype=np.float64), axis=-1)
    return np.where(base > 0, np.log(np.maximum(length, 1e-12) / np.maximum(base, 1e-12)), 0.0)
