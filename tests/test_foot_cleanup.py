"""Plausibility measures on hand-worked motions, and the planted-feet stage against them."""

import numpy as np
import pytest

from osdbench.core import plausibility as pl
from osdbench.core import state
from osdbench.core.skeleton import N_KEYPOINTS, Skeleton
from osdbench.data import foot_cleanup as fc
from osdbench.data.ik import keypoints_of


def _standing(frames: int = 20) -> np.ndarray:
    """The rest pose's keypoints (T, 26, 3) with the lowest foot point on the floor."""
    q = state.identity_q(frames).numpy()
    kp = keypoints_of(q, np.zeros(N_KEYPOINTS))
    return kp - np.r_[0.0, 0.0, kp[:, pl.SOLE, 2].min()]


def test_measures_by_hand():
    kp = _standing()
    stance = np.ones((20, 2))
    assert pl.stance_slide(kp, stance) == 0.0 and pl.penetration(kp) == 0.0 and pl.jitter(kp) == 0.0
    slid = kp.copy()
    slid[:, pl.SOLE[0], 0] += 0.01 * np.arange(20)[:, None]  # the left foot slides 1 cm a frame along x
    # the left foot's 19 steps of 10 mm and the right foot's 19 of 0, averaged
    assert pl.stance_slide(slid, stance) == pytest.approx(5.0)
    assert pl.stance_slide(slid, np.c_[np.ones(20), np.zeros(20)]) == pytest.approx(10.0)
    sunk = kp - np.r_[0.0, 0.0, 0.02]
    assert pl.penetration(sunk) == pytest.approx(20.0) and pl.stance_float(sunk, stance) == 0.0
    lifted = kp + np.r_[0.0, 0.0, 0.03]
    assert pl.stance_float(lifted, stance) == pytest.approx(30.0) and pl.penetration(lifted) == 0.0
    shaky = kp.copy()
    shaky[1::2] += np.r_[0.0, 0.001, 0.0]  # 1 mm up and down every other frame: second difference 2 mm
    assert pl.jitter(shaky) == pytest.approx(2.0)
    stretched = kp.copy()
    stretched[::2, 2] += np.r_[0.0, 0.0, -0.004]  # the left knee 4 mm lower on every other frame
    assert pl.bone_spread(stretched) > 0.0 and pl.bone_spread(kp) == pytest.approx(0.0, abs=1e-9)


def test_stance_from_probabilities_closes_gaps_and_drops_blips():
    rho = np.zeros((12, 2))
    rho[2:6, 0] = 0.9
    rho[4, 0] = 0.3  # a one-frame gap inside a stance
    rho[9, 1] = 0.9  # a one-frame blip
    st = fc.stance_from_probabilities(rho)
    assert st[:, 0].tolist() == [0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0]
    assert st[:, 1].sum() == 0
    assert fc.segments(st[:, 0] > 0.5) == [(2, 6)]


def test_pinned_targets_hold_one_place_on_the_floor():
    kp = _standing(10) + np.r_[0.0, 0.0, 0.02]  # floating 2 cm
    kp[:, pl.SOLE[1], 1] += 0.005 * np.arange(10)[:, None]  # the right foot slides along y
    stance = np.zeros((10, 2))
    stance[:, 1] = 1.0
    targets, weights = fc.pinned_targets(kp, stance, ramp=1)
    right = targets[:, pl.SOLE[1]]
    assert np.allclose(right[..., :2], right[:1, :, :2])  # one horizontal place for the whole stance
    assert np.allclose(right[..., 2].min(-1), 0.0)  # its lowest point on the floor
    assert np.allclose(targets[:, pl.SOLE[0]], kp[:, pl.SOLE[0]])  # the swing foot stays where it was
    assert weights[:, pl.SOLE[1]].min() == fc.PIN_WEIGHT and weights[:, pl.SOLE[0]].max() == 1.0


def test_plant_feet_stops_a_sliding_floating_stance_foot():
    """The rest pose drifting 5 mm a frame forward, 3 cm above the floor, with the left foot down: planted, that
    foot holds still on the floor (slide and float fall to a few mm) while the body keeps its path."""
    t = 16
    q = state.identity_q(t).numpy()
    q[:, state.ROOT_POS.start] = 0.005 * np.arange(t)
    kp = keypoints_of(q, np.zeros(N_KEYPOINTS))
    q[:, state.ROOT_HEIGHT] += 0.03 - kp[:, pl.SOLE, 2].min()
    stance = np.c_[np.ones(t), np.zeros(t)]
    before = keypoints_of(q, np.zeros(N_KEYPOINTS))
    after = keypoints_of(fc.plant_feet(q, None, stance, iters=200, lr=0.02, ramp=1), np.zeros(N_KEYPOINTS))
    assert pl.stance_slide(before, stance) == pytest.approx(5.0)
    assert pl.stance_slide(after, stance) < 1.5
    assert pl.stance_float(before, stance) == pytest.approx(30.0, abs=0.5)
    assert pl.stance_float(after, stance) < 8.0
    head = 25
    assert np.abs(after[:, head, 0] - before[:, head, 0]).max() < 0.03  # the body still goes where it went


def test_bone_log_scales_invert_a_scaled_skeleton():
    bones = Skeleton.scaled(1.1).offsets
    assert np.allclose(fc.bone_log_scales(bones)[1:], np.log(1.1), atol=1e-9)
