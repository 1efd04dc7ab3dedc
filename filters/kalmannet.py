"""``kalmannet``: the learned Kalman gain (KalmanNet-style GRU, paper eq. 5 and appendix A).

The GRU reads the state features plus the four difference features (evolution, update, innovation,
observation); a linear layer on [GRU output, OSDNet state embedding] outputs a full 67 x 67 gain,
with its bias initialised so that diag(K) = ``init_diag`` (0.5 in the paper) and off-diagonals 0, its
weights at ``init_weight_std``; in training ``dropout`` (the authors' p = 0.9) acts on its input.
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench import state
from osdbench.registry import FILTERS
from osdbench.rollout_linear import RolloutLinear

from .base import Filter


@FILTERS.register("kalmannet")
class KalmanNetGain(Filter):
    name = "kalmannet"
    fuses = True
    learned = True

    def __init__(self, feature_dim: int, embedding_dim: int, gru_size: int = 128, init_diag: float = 0.5,
                 init_weight_std: float = 1e-3, dropout: float = 0.9, online: bool = True):
        super().__init__()
        d = state.Q_DIM
        self.input = nn.Sequential(RolloutLinear(feature_dim, gru_size), nn.LayerNorm(gru_size), nn.LeakyReLU())
        self.gru = nn.GRUCell(gru_size, gru_size)
        self.dropout = nn.Dropout(p=float(dropout))
        self.out = RolloutLinear(gru_size + embedding_dim, d * d)
        nn.init.normal_(self.out.weight, std=float(init_weight_std))
        with torch.no_grad():
            self.out.bias.copy_((init_diag * torch.eye(d)).flatten())
        self.gru_size = gru_size

    def init_gain_state(self, batch: int, device, dtype):
        return torch.zeros(batch, self.gru_size, device=device, dtype=dtype)

    def gain(self, features: torch.Tensor, embedding: torch.Tensor, h: torch.Tensor, t: int):
        """features (B, F), embedding (B, E), hidden (B, G) -> K (B, 67, 67), hidden."""
        h = self.gru(self.input(features), h)
        k = self.out(self.dropout(torch.cat([h, embedding], -1))).view(-1, state.Q_DIM, state.Q_DIM)
        return k, h
