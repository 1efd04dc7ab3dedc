"""The held-out estimator errors (``osdbench/data/joint_noise.py``): each model's error has the character its
docstring claims (white vs slowly varying, depth vs image plane, bursts on one limb), checked on a static pose
where the error is all there is."""

from __future__ import annotations

import numpy as np
import pytest

from osdbench.data import joint_noise

T, J, FPS = 500, 17, 25.0
LIMBS = {"l_arm": [11, 12, 13], "r_arm": [14, 15, 16], "l_leg": [4, 5, 6], "r_leg": [1, 2, 3]}


def _static():
    rng = np.random.default_rng(0)
    pose = rng.normal(scale=0.3, size=(J, 3)) + [0.0, 0.0, 1.0]
    return np.repeat(pose[None], T, 0)


def _lag1(e):
    """Mean lag-1 autocorrelation of the error's coordinates (T, J, 3)."""
    x = e.reshape(T, -1) - e.reshape(T, -1).mean(0)
    return float(((x[1:] * x[:-1]).sum(0) / (x * x).sum(0)).mean())


def test_clean_is_the_input_and_an_unknown_model_is_one_line():
    j = _static()
    np.testing.assert_array_equal(joint_noise.noisy_joints(j, "clean", np.random.default_rng(0), FPS, LIMBS), j)
    with pytest.raises(ValueError, match="joint noise model 'blur': expected one of clean, per_frame"):
        joint_noise.noisy_joints(j, "blur", np.random.default_rng(0), FPS, LIMBS)


def test_per_frame_error_is_white_and_largest_along_the_camera_ray():
    j = _static()
    rng = np.random.default_rng(1)
    cam, axis = joint_noise.camera_pose(np.random.default_rng(1), j[0].mean(0), (3.5, 6.0), (0.8, 1.8))
    e = joint_noise.per_frame(j, rng, FPS, cam, axis, LIMBS) - j
    assert abs(_lag1(e)) < 0.1
    along = np.abs(e @ axis).mean()
    across = np.linalg.norm(e - (e @ axis)[..., None] * axis, axis=-1).mean()
    assert along > 1.5 * across / np.sqrt(2)  # per axis: depth is the estimator's weak direction


def test_temporal_error_varies_slowly():
    j = _static()
    e = joint_noise.noisy_joints(j, "temporal", np.random.default_rng(2), FPS, LIMBS) - j
    assert _lag1(e) > 0.8
    assert 0.03 < np.linalg.norm(e, axis=-1).mean() < 0.3


def test_occlusion_bursts_swing_one_limb_most_at_its_tip():
    j = _static()
    rng = np.random.default_rng(3)
    cam, axis = joint_noise.camera_pose(np.random.default_rng(9), j[0].mean(0), (3.5, 6.0), (0.8, 1.8))
    e = joint_noise.occlusion(j, rng, FPS, cam, axis, LIMBS)
    scale_free = e - (cam + (j - cam) * np.median(np.linalg.norm(e - cam, axis=-1) / np.linalg.norm(j - cam, axis=-1)))
    big = np.linalg.norm(scale_free, axis=-1) > 0.06  # (T, J): well above the 12 mm jitter
    limb_joints = sorted(k for v in LIMBS.values() for k in v)
    assert big.any() and not big[:, [k for k in range(J) if k not in limb_joints]].any()
    tips = [v[-1] for v in LIMBS.values()]
    roots = [v[0] for v in LIMBS.values()]
    assert big[:, tips].sum() > big[:, roots].sum()
