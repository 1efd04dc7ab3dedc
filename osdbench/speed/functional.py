"""Functional forms of module chains for the inference path (at batch 1 a step is bound by call count)."""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F


def norm_act(norm: nn.LayerNorm, act: nn.LeakyReLU, x: torch.Tensor) -> torch.Tensor:
    """``act(norm(x))`` as two functional calls: the inference path skips the module calls (at batch 1 a
    step is bound by call count, not arithmetic)."""
    return F.leaky_relu(F.layer_norm(x, norm.normalized_shape, norm.weight, norm.bias, norm.eps), act.negative_slope)
