"""Classical Kalman filters from filterpy: ``classical_kf`` (fusion, Q = r I, R = I) and ``kin_only_kf``.

Both gains are data-independent: the Riccati recursion depends only on the model matrices, so filterpy's
``KalmanFilter.predict/update`` is run once per sequence length (on dummy measurements) to record the
gain schedule K_t, which is then applied batched in torch (exactly what filterpy would compute; tested
against filterpy step by step in ``tests/test_filters.py``).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import torch
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from osdbench.core import state
from osdbench.plumbing.registry import FILTERS

from .base import Filter, renormalize


@lru_cache(maxsize=64)
def fusion_gain_schedule(ratio: float, n_steps: int, dim: int = state.Q_DIM) -> np.ndarray:
    """Gains (n_steps, dim, dim) of filterpy's KalmanFilter with F = H = I, Q = ratio I, R = I, P0 = R.

    Step t's gain is the one used to fuse the observation of frame t+1 with the physics prediction.
    Every matrix of this model is a multiple of I, so ``dim=1`` gives the scalar k_t with K_t = k_t I.
    """
    kf = KalmanFilter(dim_x=dim, dim_z=dim)
    kf.F = np.eye(dim)
    kf.H = np.eye(dim)
    kf.Q = ratio * np.eye(dim)
    kf.R = np.eye(dim)
    kf.P = np.eye(dim)  # the state starts at the first observation: its uncertainty is R
    gains = np.empty((n_steps, dim, dim))
    z = np.zeros(dim)
    for t in range(n_steps):
        kf.predict()
        kf.update(z)
        gains[t] = kf.K
    return gains


@lru_cache(maxsize=64)
def converged_fusion_gains(ratio: float, tol: float = 1e-12) -> np.ndarray:
    """Scalar gains k_t (n,) of :func:`fusion_gain_schedule` (K_t = k_t I), run until k_t has converged.

    Beyond the returned length the gain is the steady-state value ``k[-1]`` (change per step < ``tol``).
    """
    n = 256
    while True:
        k = fusion_gain_schedule(ratio, n, 1)[:, 0, 0]
        if abs(k[-1] - k[-2]) < tol or n >= 1 << 20:
            return k
        n *= 4


@lru_cache(maxsize=64)
def constant_velocity_schedule(dt: float, process_noise: float, measurement_noise: float, n_steps: int):
    """filterpy constant-velocity model for one coordinate: (F (2, 2), gains (n_steps, 2, 1)).

    State [position, velocity]; Q from ``Q_discrete_white_noise`` (variance ``process_noise`` per
    frame^3, scaled to dt), R = ``measurement_noise``; P0 = diag(R, 10 R).
    """
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.F = np.array([[1.0, dt], [0.0, 1.0]])
    kf.H = np.array([[1.0, 0.0]])
    kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=process_noise)
    kf.R = np.array([[measurement_noise]])
    kf.P = np.diag([measurement_noise, 10.0 * measurement_noise])
    gains = np.empty((n_steps, 2, 1))
    for t in range(n_steps):
        kf.predict()
        kf.update(np.zeros(1))
        gains[t] = kf.K
    return kf.F.copy(), gains


@FILTERS.register("classical_kf")
class ClassicalKF(Filter):
    """Fusion with filterpy's gain schedule for Q/R = ``ratio`` (Table 4's cKF rows)."""

    name = "classical_kf"
    fuses = True

    def __init__(self, ratio: float):
        super().__init__()
        self.ratio = float(ratio)
        k = torch.as_tensor(converged_fusion_gains(self.ratio))
        self.register_buffer("schedule", k, persistent=False)  # (n,) float64, moves with the module
        self.register_buffer("eye", torch.eye(state.Q_DIM, dtype=torch.float64), persistent=False)

    def gain(self, features, embedding, s, t, mass_matrix=None):
        """K (B, 67, 67) = k_t I for loop step t (int, or a (B,) tensor: each sequence's; fusing observation t+1)."""
        t = torch.as_tensor(t, device=self.schedule.device).clamp(max=self.schedule.shape[0] - 1)
        k = (self.schedule[t].reshape(-1, 1, 1) * self.eye).to(features.dtype)
        return k.expand(features.shape[0], -1, -1), s


@FILTERS.register("kin_only_kf")
class KinematicKF(Filter):
    """Constant-velocity filterpy KF on each observation coordinate, no physics (cKF_kin_only)."""

    name = "kin_only_kf"

    def __init__(self, process_noise: float, measurement_noise: float):
        super().__init__()
        self.process_noise = float(process_noise)
        self.measurement_noise = float(measurement_noise)
        self.dt = 1.0  # in frames: noise parameters are per frame

    def _schedule(self, t: int, like: torch.Tensor):
        n = 256 * (t // 256 + 1)
        f, gains = constant_velocity_schedule(self.dt, self.process_noise, self.measurement_noise, n)
        return (torch.as_tensor(f, dtype=like.dtype, device=like.device),
                torch.as_tensor(gains[t - 1], dtype=like.dtype, device=like.device))

    def init_observation_state(self, obs0):
        # per coordinate [position, velocity]: (B, 67, 2); quaternion sign tracked by hemisphere alignment
        return torch.stack([obs0, torch.zeros_like(obs0)], -1)

    def step_observation(self, obs_t, s, t: int):
        f, k = self._schedule(t, obs_t)
        z = state.align_quat_hemisphere(obs_t, s[..., 0])
        x = s @ f.T  # predict: x = F x (row vectors)
        innov = z - x[..., 0]
        x = x + innov[..., None] * k[:, 0]
        return renormalize(x[..., 0]), x
