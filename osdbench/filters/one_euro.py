"""``one_euro``: the One-Euro filter (Casiez, Roussel and Vogel, CHI 2012) on every observation coordinate.

Online (causal). Per coordinate, with sampling rate f (the data's fps) and smoothing factor
a(c) = 1 / (1 + f / (2 pi c)) for a cutoff c (Hz)::

    dx_t    = (x_t - xhat_{t-1}) f                 (0 at the first frame)
    dxhat_t = dxhat_{t-1} + a(d_cutoff) (dx_t - dxhat_{t-1})
    c_t     = min_cutoff + beta |dxhat_t|
    xhat_t  = xhat_{t-1} + a(c_t) (x_t - xhat_{t-1})      (xhat_0 = x_0)

Slow motion is smoothed hard (cutoff near ``min_cutoff``), fast motion passes with little lag (the cutoff
grows with the speed). The root quaternion is filtered component-wise after aligning its sign with the
previous output, then re-normalised. Tested step by step against the ``OneEuroFilter`` package.
"""

from __future__ import annotations

import math

import torch

from osdbench.core import state
from osdbench.plumbing.registry import FILTERS

from .base import Filter, renormalize


@FILTERS.register("one_euro")
class OneEuroFilter(Filter):
    name = "one_euro"

    def __init__(self, fps: float, min_cutoff: float, beta: float, d_cutoff: float):
        super().__init__()
        self.fps, self.min_cutoff = float(fps), float(min_cutoff)
        self.beta, self.d_cutoff = float(beta), float(d_cutoff)

    def _alpha(self, cutoff):
        return 1.0 / (1.0 + self.fps / (2 * math.pi * cutoff))

    def init_observation_state(self, obs0: torch.Tensor):
        """(filtered value, filtered derivative), each (B, 67)."""
        return obs0, torch.zeros_like(obs0)

    def step_observation(self, obs_t: torch.Tensor, s, t: int):
        x_prev, dx_prev = s
        x = state.align_quat_hemisphere(obs_t, x_prev)
        dx = (x - x_prev) * self.fps
        dx_hat = dx_prev + self._alpha(self.d_cutoff) * (dx - dx_prev)
        cutoff = self.min_cutoff + self.beta * dx_hat.abs()
        x_hat = x_prev + self._alpha(cutoff) * (x - x_prev)
        return renormalize(x_hat), (x_hat, dx_hat)
