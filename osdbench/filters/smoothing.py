"""Offline (whole-sequence) smoothing of the observation with scipy: ``median`` and ``gaussian``.

Both are **offline**: the output at frame t uses future observations. The root quaternion is smoothed
component-wise after aligning its sign along the sequence, then re-normalised.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.signal import medfilt

from osdbench.core import state
from osdbench.plumbing.registry import FILTERS

from .base import Filter, renormalize


def _continuous_quats(obs: np.ndarray) -> np.ndarray:
    """Flip root quaternion signs so consecutive frames lie in the same hemisphere (B, T, 67)."""
    q = torch.from_numpy(obs)
    quat = state.root_quat(q).numpy()
    dots = np.sum(quat[:, 1:] * quat[:, :-1], -1)
    sign = np.concatenate([np.ones((quat.shape[0], 1)), np.cumprod(np.where(dots < 0, -1.0, 1.0), 1)], 1)
    return state.with_root_quat(q, torch.from_numpy(quat * sign[..., None])).numpy()


class _Smoother(Filter):
    online = False
    # subclasses define _smooth(x (B, T, 67) numpy) -> (B, T, 67)

    def preprocess(self, obs: torch.Tensor) -> torch.Tensor:
        x = _continuous_quats(obs.detach().double().cpu().numpy())
        y = self._smooth(x)
        return renormalize(torch.from_numpy(y)).to(obs)

    def step_observation(self, obs_t, s, t):
        raise TypeError(f"filter {self.name!r} is offline (whole sequence); it has no online step")


@FILTERS.register("median")
class MedianFilter(_Smoother):
    """``scipy.signal.medfilt`` along time with an odd ``kernel`` (edges zero-padded by scipy, so the
    first and last kernel//2 frames are computed with edge replication here instead)."""

    name = "median"

    def __init__(self, kernel: int):
        super().__init__()
        self.kernel = int(kernel)

    def _smooth(self, x):
        pad = self.kernel // 2
        xp = np.pad(x, ((0, 0), (pad, pad), (0, 0)), mode="edge")
        y = medfilt(xp, kernel_size=(1, self.kernel, 1))
        return y[:, pad: pad + x.shape[1]]


@FILTERS.register("gaussian")
class GaussianFilter(_Smoother):
    """``scipy.ndimage.gaussian_filter1d`` along time with standard deviation ``sigma`` frames."""

    name = "gaussian"

    def __init__(self, sigma: float):
        super().__init__()
        self.sigma = float(sigma)

    def _smooth(self, x):
        return gaussian_filter1d(x, sigma=self.sigma, axis=1, mode="nearest")
