"""Filters against filterpy / scipy run independently, and the no-look-ahead property of online rows."""

import components
import numpy as np
import pytest
import torch
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.ndimage import gaussian_filter1d

import osdbench.filters  # noqa: F401
from osdbench.core import state
from osdbench.plumbing.config import compose
from osdbench.plumbing.registry import FILTERS

from .conftest import random_q


@pytest.mark.parametrize("ratio", [100.0, 0.1])
def test_classical_kf_gain_matches_filterpy_step_by_step(ratio, rng):
    """Our batched torch recursion with the cached gain schedule == filterpy run on the same data."""
    t_len, dim = 30, state.Q_DIM
    z = np.cumsum(rng.normal(size=(t_len, dim)) * 0.1, 0)
    kf = KalmanFilter(dim_x=dim, dim_z=dim)
    kf.F, kf.H, kf.Q, kf.R, kf.P = np.eye(dim), np.eye(dim), ratio * np.eye(dim), np.eye(dim), np.eye(dim)
    kf.x = z[0].copy()
    ref = [z[0].copy()]
    for t in range(1, t_len):
        kf.predict()
        kf.update(z[t])
        ref.append(kf.x.copy())
    filt = FILTERS.build({"name": "classical_kf", "ratio": ratio})
    zt = torch.from_numpy(z)[None].repeat(3, 1, 1)  # batch of 3 identical sequences
    x = zt[:, 0]
    ours = [x]
    for t in range(1, t_len):
        k, _ = filt.gain(x, None, None, t - 1)  # F = I: the "physics" prediction is x itself
        x = x + (k @ (zt[:, t] - x).unsqueeze(-1)).squeeze(-1)
        ours.append(x)
    ours = torch.stack(ours, 1).numpy()
    assert np.abs(ours - np.asarray(ref)[None]).max() <= 1e-6


def test_kin_only_kf_matches_filterpy(rng):
    t_len = 40
    q = random_q(rng, 1)[0]
    traj = np.repeat(q[None], t_len, 0)
    traj[:, state.JOINT_ANGLES] += np.cumsum(rng.normal(size=(t_len, 60)) * 0.05, 0)
    traj[:, state.ROOT_POS] += np.cumsum(rng.normal(size=(t_len, 3)) * 0.02, 0)
    filt = FILTERS.build({"name": "kin_only_kf", "process_noise": 0.3, "measurement_noise": 2.0})
    ours = filt.preprocess(torch.from_numpy(traj)[None])[0].numpy()
    for coord in (0, 2, 10, 40):  # position and joint coordinates (the quaternion is re-normalised)
        kf = KalmanFilter(dim_x=2, dim_z=1)
        kf.F = np.array([[1.0, 1.0], [0.0, 1.0]])
        kf.H = np.array([[1.0, 0.0]])
        kf.Q = Q_discrete_white_noise(dim=2, dt=1.0, var=0.3)
        kf.R = np.array([[2.0]])
        kf.P = np.diag([2.0, 20.0])
        kf.x = np.array([traj[0, coord], 0.0])
        ref = [traj[0, coord]]
        for t in range(1, t_len):
            kf.predict()
            kf.update(np.array([traj[t, coord]]))
            ref.append(kf.x[0])
        assert np.abs(ours[:, coord] - np.asarray(ref)).max() <= 1e-6


def test_gaussian_and_median_match_scipy(rng):
    obs = torch.from_numpy(random_q(rng, 2))[:, None].repeat(1, 25, 1)
    obs[..., state.JOINT_ANGLES] += torch.from_numpy(rng.normal(size=(2, 25, 60)) * 0.1)
    g = FILTERS.build({"name": "gaussian", "sigma": 1.5}).preprocess(obs)
    ref = gaussian_filter1d(obs.numpy(), 1.5, axis=1, mode="nearest")
    assert np.allclose(g[..., state.JOINT_ANGLES].numpy(), ref[..., state.JOINT_ANGLES], atol=1e-9)
    m = FILTERS.build({"name": "median", "kernel": 5}).preprocess(obs)
    x = obs.numpy()[0, :, 10]
    assert np.isclose(m[0, 12, 10].item(), np.median(x[10:15]))
    assert FILTERS.get("median").online is False


def test_kalmannet_initial_gain_diagonal():
    n_features = 349 + 4 * 67  # the authors' gain input (osdbench/core/features.py)
    f = components.filter_("kalmannet", feature_dim=n_features, embedding_dim=16, gru_size=8,
                           reads_mass_matrix=False)
    f.eval()  # dropout (training only) off: the gain used at inference
    h = f.init_gain_state(4, "cpu", torch.float32)
    k, _ = f.gain(torch.randn(4, n_features), torch.randn(4, 16), h, 0)
    assert k.shape == (4, 67, 67)
    assert torch.allclose(torch.diagonal(k, dim1=-2, dim2=-1), torch.full((4, 67), 0.5), atol=0.05)
    off = k - torch.diag_embed(torch.diagonal(k, dim1=-2, dim2=-1))
    assert off.abs().max() < 0.05


def test_one_euro_matches_the_reference_package(rng):
    one_euro_ref = pytest.importorskip("OneEuroFilter").OneEuroFilter
    t_len, fps = 60, 25.0
    walk = np.cumsum(rng.normal(scale=0.05, size=(2, t_len, 67)), 1)
    walk[..., 3:6] *= 0.01  # small root rotations: no hemisphere flips along the sequence
    obs = torch.from_numpy(walk)
    obs[..., 66] = 1.0
    filt = FILTERS.build({"name": "one_euro", "fps": fps, "min_cutoff": 0.8, "beta": 0.3, "d_cutoff": 1.2})
    ours = filt.preprocess(obs).numpy()
    for b, coord in ((0, 0), (1, 2), (0, 10), (1, 40)):  # root position and joint angles (not renormalised)
        ref = one_euro_ref(freq=fps, mincutoff=0.8, beta=0.3, dcutoff=1.2)
        want = [ref(float(v)) for v in walk[b, :, coord]]
        assert np.allclose(ours[b, :, coord], want, atol=1e-12), (b, coord)


def test_savgol_keeps_polynomials_and_matches_scipy(rng):
    from scipy.signal import savgol_filter

    t = np.arange(30, dtype=float)
    obs = torch.zeros(1, 30, 67, dtype=torch.float64)
    obs[..., 66] = 1.0
    obs[0, :, 10] = torch.from_numpy(0.01 * t**2 - 0.2 * t + 1.0)  # degree 2: passes a window-9, order-2 fit
    noisy = obs.clone()
    noisy[0, :, 20] = torch.from_numpy(rng.normal(size=30))
    y = FILTERS.build({"name": "savgol", "window": 9, "order": 2}).preprocess(noisy).numpy()
    assert np.allclose(y[0, :, 10], obs[0, :, 10].numpy(), atol=1e-10)
    assert np.allclose(y[0, :, 20], savgol_filter(noisy[0, :, 20].numpy(), 9, 2, mode="interp"), atol=1e-12)
    short = FILTERS.build({"name": "savgol", "window": 9, "order": 2}).preprocess(noisy[:, :5])
    assert short.shape == (1, 5, 67) and torch.isfinite(short).all()


ONLINE_ROWS = [
    ["filter=none", "dynamics=none"],
    ["filter=one_euro", "dynamics=none"],
    ["filter=kin_only_kf", "dynamics=none"],
    ["filter=none", "dynamics=pd_inertia_bias"],
    ["filter=classical_kf", "dynamics=pd_inertia_bias"],
    ["filter=kalmannet", "dynamics=pd"],
    ["filter=kalmannet", "dynamics=pd_inertia_bias"],
]


@pytest.mark.parametrize("row", ONLINE_ROWS, ids=lambda r: "+".join(o.split("=")[1] for o in r))
def test_online_rows_do_not_look_ahead(row, smoke_windows):
    """Changing observations after frame k must leave outputs 0..k bit-identical (rollout and tracker)."""
    from osdbench.method.system import OSDSystem
    from osdbench.method.tracker import OnlineTracker

    torch.manual_seed(0)
    cfg = compose(["profile=smoke"] + row)
    system = OSDSystem.from_config(cfg).eval()
    obs = smoke_windows[:2, :12]
    changed = obs.clone()
    k = 6
    changed[:, k + 1:] += 0.3
    with torch.no_grad():
        a = system.rollout(obs)["q"]
        b = system.rollout(changed)["q"]
    assert torch.equal(a[:, : k + 1], b[:, : k + 1])
    assert not torch.equal(a[:, k + 1:], b[:, k + 1:])
    tracker = OnlineTracker(system)
    frames = torch.stack([tracker.step(obs[:, t]) for t in range(obs.shape[1])], 1)
    assert torch.allclose(frames, a, atol=1e-6)


def test_offline_filters_refuse_online_tracking():
    from osdbench.method.system import ConfigurationError, OSDSystem
    from osdbench.method.tracker import OnlineTracker

    system = OSDSystem.from_config(compose(["profile=smoke", "filter=gaussian", "dynamics=none"]))
    with pytest.raises(ConfigurationError, match="offline"):
        OnlineTracker(system)


def test_fusing_filter_needs_dynamics():
    from osdbench.method.system import ConfigurationError, OSDSystem

    with pytest.raises(ConfigurationError, match="needs dynamics"):
        OSDSystem.from_config(compose(["profile=smoke", "filter=kalmannet", "dynamics=none"]))


def test_classical_kf_gain_far_beyond_the_recorded_schedule():
    """Long sequences use the steady-state gain; it equals filterpy's full 67-dim gain after many steps."""
    ratio = 0.1
    kf = KalmanFilter(dim_x=state.Q_DIM, dim_z=state.Q_DIM)
    kf.F, kf.H, kf.Q, kf.R, kf.P = (np.eye(state.Q_DIM), np.eye(state.Q_DIM), ratio * np.eye(state.Q_DIM),
                                    np.eye(state.Q_DIM), np.eye(state.Q_DIM))
    for _ in range(300):
        kf.predict()
        kf.update(np.zeros(state.Q_DIM))
    filt = FILTERS.build({"name": "classical_kf", "ratio": ratio})
    x = torch.zeros(2, state.Q_DIM, dtype=torch.float64)
    for t in (299, 10**6, torch.tensor(10**6)):
        k, _ = filt.gain(x, None, None, t)
        assert k.shape == (2, state.Q_DIM, state.Q_DIM)
        assert np.abs(k[0].numpy() - kf.K).max() <= 1e-12


def test_rts_matches_filterpy_smoother_per_coordinate(rng):
    from filterpy.common import Q_discrete_white_noise
    from filterpy.kalman import KalmanFilter

    rest = torch.zeros(2, 30, 67, dtype=torch.float64)
    rest[..., 66] = 1.0
    noisy = torch.from_numpy(rng.normal(size=(2, 30, 67)) * 0.01) + rest
    y = FILTERS.build({"name": "rts", "process_noise": 0.5, "measurement_noise": 2.0}).preprocess(noisy).numpy()
    z = noisy[1, :, 40].numpy()
    kf = KalmanFilter(dim_x=2, dim_z=1)  # the oracle: filterpy step by step, then its own rts_smoother
    kf.F, kf.H = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    kf.Q, kf.R = Q_discrete_white_noise(dim=2, dt=1.0, var=0.5), np.array([[2.0]])
    kf.x, kf.P = np.array([[z[0]], [0.0]]), np.diag([2.0, 20.0])
    xs, ps = [kf.x.copy()], [kf.P.copy()]
    for zt in z[1:]:
        kf.predict()
        kf.update(np.array([[zt]]))
        xs.append(kf.x.copy())
        ps.append(kf.P.copy())
    expected = kf.rts_smoother(np.array(xs), np.array(ps))[0][:, 0, 0]
    np.testing.assert_allclose(y[1, :, 40], expected, atol=1e-10)
    still = rest[:1].clone()
    still[0, :, 0] = 0.7  # a constant passes unchanged (the prior's zero velocity agrees with it)
    out = components.filter_("rts").preprocess(still)
    np.testing.assert_allclose(out[0, :, 0].numpy(), 0.7, atol=1e-12)
