"""``kalmannet``: the learned Kalman gain (KalmanNet-style GRU, paper eq. 5 and appendix A).

The GRU reads the input of ``osdbench/core/features.py`` (``model.gain_input``: the authors' [state vector,
(mass matrix), four differences] or the compact [q, qd, four differences]). Two architectures
(``filter.architecture``):

* ``authors`` (``common/networks.py``): the GRU straight on its input; then [LeakyReLU(Linear(LayerNorm-LeakyReLU
  of the GRU's output)), LeakyReLU(Linear(OSDNet's trunk output))], each ``head_width`` wide, through dropout to a
  Linear that outputs the 67 x 67 gain;
* ``projected`` (ours before issue 53): a Linear + LayerNorm + LeakyReLU projection before the GRU, and one
  Linear on [GRU output, trunk output].

The last layer's bias starts so that diag(K) = ``init_diag`` (0.5 in the paper), off-diagonals 0 (the authors add
N(0, ``init_weight_std``^2) to that bias; ``projected`` does not), its weights at ``init_weight_std``; in training
``dropout`` (the authors' p = 0.9) acts on its input.
"""

from __future__ import annotations

from itertools import islice

import torch
from torch import nn

from osdbench.core import state
from osdbench.plumbing.registry import FILTERS
from osdbench.speed.functional import norm_act
from osdbench.speed.rollout_linear import RolloutLinear
from osdbench.speed.symmetric_fold import SymmetricTail, folding

from .base import Filter

ARCHITECTURES = ("authors", "projected")


@FILTERS.register("kalmannet")
class KalmanNetGain(Filter):
    name = "kalmannet"
    fuses = True
    learned = True
    #: sizes and inputs the system provides (``osdbench.method.system.SystemContext``), besides the YAML
    requires = ("feature_dim", "embedding_dim", "gru_size", "reads_mass_matrix")

    def __init__(self, architecture: str, head_width: int, init_diag: float, init_weight_std: float, dropout: float,
                 feature_dim: int, embedding_dim: int, gru_size: int, reads_mass_matrix: bool):
        """feature_dim: the gain input's length, the mass matrix (its last 66^2 values) included when the
        GRU reads it (``reads_mass_matrix``); embedding_dim: OSDNet's trunk width; gru_size: the GRU's;
        head_width: the two branches' width (``architecture: authors``)."""
        super().__init__()
        if architecture not in ARCHITECTURES:
            raise ValueError(f"filter.architecture must be one of {', '.join(ARCHITECTURES)}, got {architecture!r}")
        d = state.Q_DIM
        self.architecture = architecture
        self.dropout = nn.Dropout(p=float(dropout))
        if architecture == "authors":
            self.gru = nn.GRUCell(feature_dim, gru_size)
            self.gru_norm = nn.LayerNorm(gru_size)
            self.gru_branch = RolloutLinear(gru_size, head_width)
            self.trunk_branch = RolloutLinear(embedding_dim, head_width)
            self.act = nn.LeakyReLU()
            self.out = RolloutLinear(2 * head_width, d * d)
        else:
            self.input = nn.Sequential(RolloutLinear(feature_dim, gru_size), nn.LayerNorm(gru_size), nn.LeakyReLU())
            self._input_tail = (self.input[1], self.input[2])  # a tuple: not registered twice as submodules
            self.gru = nn.GRUCell(gru_size, gru_size)
            self.out = RolloutLinear(gru_size + embedding_dim, d * d)
        nn.init.normal_(self.out.weight, std=float(init_weight_std))
        with torch.no_grad():
            bias = (init_diag * torch.eye(d)).flatten()
            if architecture == "authors":
                bias = bias + float(init_weight_std) * torch.randn(d * d)
            self.out.bias.copy_(bias)
        self.gru_size = gru_size
        self.reads_mass_matrix = bool(reads_mass_matrix)
        self._mass_tail = SymmetricTail(state.QD_DIM)  # inference: M's symmetry halves its weights

    def symmetric_folds(self):
        """(fold, layer) pairs for :func:`osdbench.speed.symmetric_fold.refresh` (used when the GRU reads M)."""
        return [(self._mass_tail, self.input[0])] if self.reads_mass_matrix and self.architecture != "authors" else []

    def init_gain_state(self, batch: int, device, dtype):
        return torch.zeros(batch, self.gru_size, device=device, dtype=dtype)

    def gain(self, features: torch.Tensor, embedding: torch.Tensor, h: torch.Tensor, t: int,
             mass_matrix: torch.Tensor | None = None):
        """features (B, F), embedding (B, E), hidden (B, G), mass_matrix (B, 66, 66) or None (a detached
        input after the features: its input gradient is skipped) -> K (B, 67, 67), hidden."""
        if self.architecture == "authors":
            x = features if mass_matrix is None else torch.cat([features, mass_matrix.flatten(1)], -1)
            h = self.gru(x, h)
            branches = torch.cat([self.act(self.gru_branch(self.act(self.gru_norm(h)))),
                                  self.act(self.trunk_branch(embedding))], -1)
            return self.out(self.dropout(branches)).view(-1, state.Q_DIM, state.Q_DIM), h
        if mass_matrix is not None and folding(self._mass_tail):
            first = self._mass_tail(self.input[0], features, mass_matrix)
        else:
            tail = None if mass_matrix is None else mass_matrix.reshape(mass_matrix.shape[0], -1)
            first = self.input[0](features, tail)
        if torch.is_grad_enabled():
            for layer in islice(self.input, 1, None):  # not ``input[1:]``: that builds a new Sequential per call
                first = layer(first)
        else:  # inference: without the module calls
            first = norm_act(*self._input_tail, first)
        h = self.gru(first, h)
        k = self.out(self.dropout(torch.cat([h, embedding], -1))).view(-1, state.Q_DIM, state.Q_DIM)
        return k, h
