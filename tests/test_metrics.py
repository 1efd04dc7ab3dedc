"""Metrics against independent oracles: scipy Procrustes, hand-built cases."""

import numpy as np
import pytest
import torch
from scipy.spatial import procrustes as scipy_procrustes

from osdbench.core import metrics
from osdbench.core.skeleton import EVAL_KEYPOINTS


def _pose(rng, b=2, t=6):
    return torch.from_numpy(rng.normal(size=(b, t, 26, 3)) * 0.3)


def test_constant_offset_gives_exact_mpjpe_g_and_zero_mpjpe(rng):
    gt = _pose(rng)
    off = torch.tensor([0.03, -0.04, 0.0], dtype=torch.float64)  # |off| = 50 mm
    pred = gt + off
    c = torch.zeros(2, 6, 2)
    m = metrics.compute_metrics(pred, gt, c)
    assert torch.allclose(m["mpjpe_g"], torch.full((2,), 50.0, dtype=torch.float64))
    assert torch.allclose(m["grp"], torch.full((2,), 50.0, dtype=torch.float64))
    assert torch.allclose(m["mpjpe"], torch.zeros(2, dtype=torch.float64), atol=1e-9)
    assert torch.allclose(m["accel"], torch.zeros(2, dtype=torch.float64), atol=1e-9)


def test_single_joint_offset_exact_mpjpe(rng):
    gt = _pose(rng)
    pred = gt.clone()
    pred[..., 25, 2] += 0.17  # head top (an eval joint) moved 170 mm
    m = metrics.compute_metrics(pred, gt, torch.zeros(2, 6, 2), ["mpjpe", "pck"])
    assert torch.allclose(m["mpjpe"], torch.full((2,), 170.0 / 17, dtype=torch.float64))
    assert torch.allclose(m["pck"], torch.full((2,), 100.0 * 15 / 16, dtype=torch.float64))


def test_procrustes_matches_scipy(rng):
    gt = _pose(rng, 1, 5)
    pred = gt * 1.3 + 0.2 * torch.from_numpy(rng.normal(size=gt.shape))
    ours = metrics.joint_errors(pred, gt, "procrustes")  # metres, (1, 5, 17)
    for t in range(5):
        x, y = pred[0, t, list(EVAL_KEYPOINTS)].numpy(), gt[0, t, list(EVAL_KEYPOINTS)].numpy()
        # scipy standardises both sets; undo its normalisation of y to get errors in metres
        y_c = y - y.mean(0)
        mtx1, mtx2, _ = scipy_procrustes(y, x)
        ref = np.linalg.norm((mtx2 - mtx1) * np.linalg.norm(y_c), axis=1)
        assert np.allclose(ours[0, t].numpy(), ref, atol=1e-9)


def test_pa_is_invariant_to_similarity(rng):
    from scipy.spatial.transform import Rotation

    gt = _pose(rng, 1, 3)
    r = torch.from_numpy(Rotation.random(random_state=1).as_matrix())
    pred = 0.7 * gt @ r.T + torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    assert metrics.mpjpe_pa(pred, gt).abs().max() < 1e-9
    assert metrics.cps(pred, gt)[0] == pytest.approx(300.0)


def test_cps_hand_case():
    gt = torch.zeros(1, 4, 26, 3, dtype=torch.float64)
    gt[..., :, 0] = torch.arange(26, dtype=torch.float64) * 0.1  # a line of points (non-degenerate not needed)
    gt[..., :, 1] = (torch.arange(26, dtype=torch.float64) % 3) * 0.05
    gt[..., :, 2] = (torch.arange(26, dtype=torch.float64) % 5) * 0.07
    pred = gt.clone()
    # frame 1: ALL correct only for theta >= worst error; perturb one eval joint far away
    pred[0, 1, 3] += torch.tensor([0.0, 0.0, 5.0], dtype=torch.float64)
    c = metrics.cps(pred, gt)
    worst = metrics.joint_errors(pred, gt, "procrustes")[0, 1].max().item() * 1000
    # frames 0, 2, 3 correct at every theta; frame 1 correct only for theta >= worst (> 300 here)
    assert worst > 300
    assert c.item() == pytest.approx(300 * 3 / 4)


def test_accel_hand_case():
    gt = torch.zeros(1, 5, 26, 3, dtype=torch.float64)
    pred = gt.clone()
    pred[0, 2, 1, 0] = 0.010  # one joint bumps 10 mm at the middle frame
    # second differences of that joint: frames 1..3 -> +10, -20, +10 mm; root unchanged
    expect = (10 + 20 + 10) / 3 / 17
    assert metrics.accel(pred, gt).item() == pytest.approx(expect)


def test_physics_metrics_hand_cases():
    t = 4
    gt = torch.zeros(1, t, 26, 3, dtype=torch.float64)
    pred = gt.clone()
    contacts = torch.zeros(1, t, 2, dtype=torch.float64)
    contacts[0, :, 0] = 1.0  # left foot in contact throughout
    pred[0, :, [3, 4, 5], 2] = -0.004  # left foot points 4 mm below ground
    pred[0, :, [8, 9, 10], 2] = 0.02  # right foot floats 20 mm (not in contact)
    for k in (3, 4, 5):
        pred[0, :, k, 0] = torch.tensor([0.0, 0.03, 0.06, 0.06])  # left foot slides 30 mm twice
    m = metrics.compute_metrics(pred, gt, contacts, metrics.PHYSICS_METRICS)
    assert m["gp"].item() == pytest.approx(4.0 * 3 / 6)  # 3 of 6 points at 4 mm
    # the paper's equation: per frame (1/6) sum_c rho_c |dz| = (3 x 4 mm) / 6, whatever the right foot does
    assert m["gd"].item() == pytest.approx(3 * 4.0 / 6)
    assert m["friction"].item() == pytest.approx((30 + 30 + 0) / 3)
    assert m["skating"].item() == pytest.approx(100.0 * 2 / 3)
    pred[0, :, 3, 0] = 0.0  # now only the ankle stays put: the foot's mean step is 20 mm, not above 20 mm
    assert metrics.compute_metrics(pred, gt, contacts, ("skating",))["skating"].item() == 0.0
    pred[0, :, 3, 0] = torch.tensor([0.0, 0.03, 0.06, 0.06])
    assert m["foot_float"].item() == pytest.approx(-4.0)  # the left foot (in contact) sinks 4 mm
    # of the moved points only keypoint 3 (left ankle) is an evaluation joint: speeds 30, 30, 0 mm/frame
    assert m["velocity"].item() == pytest.approx((30 + 30 + 0) / 3 / 17)


def test_unknown_metric():
    with pytest.raises(KeyError, match="unknown metric"):
        metrics.compute_metrics(torch.zeros(1, 3, 26, 3), torch.zeros(1, 3, 26, 3), torch.zeros(1, 3, 2), ["x"])


def test_windows_without_contact_have_no_gd_or_friction():
    """NaN for a window with no GT contact (left out of means), not a 0 that pulls the mean down."""
    import pandas as pd

    t = 5
    gt = torch.zeros(2, t, 26, 3, dtype=torch.float64)
    pred = gt.clone()
    pred[:, :, [3, 4, 5, 8, 9, 10], 2] = 0.01
    contacts = torch.zeros(2, t, 2, dtype=torch.float64)
    contacts[0, :, 1] = 1.0  # window 0: right foot down; window 1: airborne throughout
    m = metrics.compute_metrics(pred, gt, contacts, ("gd", "friction", "skating"))
    assert m["gd"][0].item() == pytest.approx(3 * 10.0 / 6) and torch.isnan(m["gd"][1])
    assert m["friction"][0].item() == pytest.approx(0.0) and torch.isnan(m["friction"][1])
    assert m["skating"][1].item() == 0.0  # % of frames with skating over the whole window: defined, 0
    assert pd.Series(m["gd"].numpy()).mean() == pytest.approx(5.0)  # the summary skips the NaN window
