"""``rts``: filterpy's Rauch-Tung-Striebel smoother over the constant-velocity Kalman filter, offline.

The same per-coordinate model as ``kin_only_kf`` (state [position, velocity], ``Q_discrete_white_noise``,
R = ``measurement_noise``, started at [z_0, 0] with P0 = diag(R, 10 R)), run forward by
``KalmanFilter.batch_filter`` and backward by ``KalmanFilter.rts_smoother``. Both passes are linear in the
measurements with data-independent gains, so the smoothed positions of a T-frame sequence are A z for a
(T, T) matrix A; A is built once per (T, noise) by running filterpy on the T unit impulses and then applied
to every coordinate of the batch in one product (exactly filterpy's output; tested against it).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from osdbench.plumbing.registry import FILTERS

from .smoothing import _Smoother


def rts_smooth_1d(z: np.ndarray, process_noise: float, measurement_noise: float, dt: float = 1.0) -> np.ndarray:
    """filterpy RTS smoothing of one coordinate's sequence z (T,): smoothed positions (T,)."""
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F = np.array([[1.0, dt], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=process_noise)
    kf.R = np.array([[measurement_noise]])
    p0 = np.diag([measurement_noise, 10.0 * measurement_noise])
    kf.x = np.array([[z[0]], [0.0]])
    kf.P = p0.copy()
    x0 = kf.x.copy()
    if len(z) == 1:
        return z.astype(float).copy()
    means, covs, _, _ = kf.batch_filter(z[1:].reshape(-1, 1, 1))
    xs = np.concatenate([x0[None], means], 0)
    ps = np.concatenate([p0[None], covs], 0)
    smoothed, _, _, _ = kf.rts_smoother(xs, ps)
    return smoothed[:, 0, 0]


@lru_cache(maxsize=32)
def smoothing_matrix(n_frames: int, process_noise: float, measurement_noise: float, dt: float = 1.0) -> np.ndarray:
    """(T, T) A with rts_smooth_1d(z) = A z: column s is the smoother's response to the unit impulse at s."""
    eye = np.eye(n_frames)
    return np.stack([rts_smooth_1d(eye[s], process_noise, measurement_noise, dt) for s in range(n_frames)], 1)


@FILTERS.register("rts")
class RTSSmoother(_Smoother):
    name = "rts"

    def __init__(self, process_noise: float, measurement_noise: float):
        super().__init__()
        self.process_noise, self.measurement_noise = float(process_noise), float(measurement_noise)
        self.dt = 1.0  # in frames, as kin_only_kf

    def _smooth(self, x):
        a = smoothing_matrix(x.shape[1], self.process_noise, self.measurement_noise, self.dt)
        return np.einsum("ts,bsc->btc", a, x)
