"""OSDNet (paper Section 3.2 and appendix A): the state-embedding trunk and the physics heads.

Trunk: ``n_layers`` x (Linear -> LayerNorm -> LeakyReLU) of width ``hidden`` over the state vector of
``osdbench/core/features.py`` (``model.state_input``: the authors' 349 values or the compact 200), optionally
followed by M(q_t) flattened (66^2). Heads on the embedding:
PD gains (2 x 66), inertia bias (66 x 66, symmetrised, only with ``pd_inertia_bias``), contact
probabilities (2) and foot forces (2 x 3) from [embedding, feet positions and velocities (36)], and the
contact Jacobians (2 x 66 x 3). The Kalman-gain module (``osdbench/filters/kalmannet.py``) reads the same embedding.
"""

from __future__ import annotations

from itertools import islice

import torch
from torch import nn
from torch.nn import functional as F

from osdbench.core import state
from osdbench.speed.functional import norm_act
from osdbench.speed.fused_heads import FusedHeads
from osdbench.speed.rollout_linear import RolloutLinear
from osdbench.speed.symmetric_fold import SymmetricTail, folding

N_FEET_FEATURES = 36  # 6 foot points x (position, velocity) x 3


def mlp(n_in: int, hidden: int, n_layers: int) -> nn.Sequential:
    layers = []
    for i in range(n_layers):
        layers += [RolloutLinear(n_in if i == 0 else hidden, hidden), nn.LayerNorm(hidden), nn.LeakyReLU()]
    return nn.Sequential(*layers)


class OSDNet(nn.Module):
    def __init__(self, state_dim: int, hidden: int, n_layers: int, feed_mass_matrix: bool, inertia_bias: bool,
                 inertia_bias_scale: float, total_mass: float, rest_jacobian: torch.Tensor | None):
        """state_dim: length of the state vector (``features.state_vector_dim``);
        rest_jacobian: (2, 66, 3) transposed foot Jacobians at the rest pose to start the Jacobian head's
        bias at (``dynamics.contacts.jacobian: predicted``), or None: the bias starts at zero (``authors``:
        the root-translation rows are the identity outside the head, ``contacts.py``)."""
        super().__init__()
        self.feed_mass_matrix = feed_mass_matrix
        n_in = state_dim + (state.QD_DIM**2 if feed_mass_matrix else 0)
        self.trunk = mlp(n_in, hidden, n_layers)
        self._trunk_layers = tuple(self.trunk)  # [Linear, LayerNorm, LeakyReLU] x n_layers, indexable cheaply
        self.pd_head = RolloutLinear(hidden, 2 * state.QD_DIM)
        self.inertia_head = RolloutLinear(hidden, state.QD_DIM**2) if inertia_bias else None
        self.inertia_bias_scale = inertia_bias_scale
        self.contact_head = nn.Sequential(RolloutLinear(hidden + N_FEET_FEATURES, hidden), nn.LeakyReLU(),
                                          RolloutLinear(hidden, 2))
        self.force_head = nn.Sequential(RolloutLinear(hidden + N_FEET_FEATURES, hidden), nn.LeakyReLU(),
                                        RolloutLinear(hidden, 6))
        self.jacobian_head = RolloutLinear(hidden, 2 * state.QD_DIM * 3)
        # inference (no autograd): M's symmetry halves the first layer's weights (symmetric_fold.py); the heads
        # are stacked into three products, the inertia bias on its upper triangle (fused_heads.py)
        self._mass_tail = SymmetricTail(state.QD_DIM)
        self._fused_heads = FusedHeads()  # inference: the five heads on the embedding in three products
        with torch.no_grad():
            if self.inertia_head is not None:
                self.inertia_head.weight.mul_(1e-3)
                self.inertia_head.bias.zero_()
            self.force_head[-1].weight.mul_(1e-2)
            self.force_head[-1].bias.copy_(torch.tensor([0.0, 0.0, 9.81 * total_mass] * 2))
            self.jacobian_head.weight.mul_(1e-3)
            if rest_jacobian is not None:
                self.jacobian_head.bias.copy_(rest_jacobian.reshape(-1).float())
            else:
                self.jacobian_head.bias.zero_()

    def symmetric_folds(self):
        """(fold, layer) pairs for :func:`osdbench.speed.symmetric_fold.refresh`."""
        folds = [(self._mass_tail, self.trunk[0])] if self.feed_mass_matrix else []
        return folds + [(self._fused_heads, self)]

    def forward(self, x, feet, m=None):
        """x: the state vector (B, state_dim), feet (B, 36), m (B, 66, 66) (read when ``feed_mass_matrix``).

        Returns a dict: embedding (B, H), raw_gains (B, 132) = [kp, kd] before the ceilings, m_bias
        (B, 66, 66) or None, contact_logit (B, 2), force (B, 2, 3), jacobian (B, 2, 66, 3).
        """
        if self.feed_mass_matrix and folding(self._mass_tail):
            first = self._mass_tail(self.trunk[0], x, m)
        else:  # the mass matrix is a detached prior: the first layer skips its input gradient
            first = self.trunk[0](x, m.reshape(m.shape[0], -1) if self.feed_mass_matrix else None)
        if folding(self._fused_heads):  # no autograd: functional trunk, stacked heads (osdbench/speed/fused_heads.py)
            layers = self._trunk_layers
            e = norm_act(layers[1], layers[2], first)
            for i in range(3, len(layers), 3):
                e = norm_act(layers[i + 1], layers[i + 2], F.linear(e, layers[i].weight, layers[i].bias))
            return self._fused_heads(self, e, feet)
        e = first
        for layer in islice(self.trunk, 1, None):  # not ``trunk[1:]``: that builds a new Sequential per call
            e = layer(e)
        raw = self.pd_head(e)
        ef = torch.cat([e, feet], -1)
        m_bias = None
        if self.inertia_head is not None:
            base = self.inertia_head(e).view(-1, state.QD_DIM, state.QD_DIM)
            m_bias = self.inertia_bias_scale * (base + base.transpose(-1, -2))
        return {
            "embedding": e,
            "raw_gains": raw,
            "m_bias": m_bias,
            "contact_logit": self.contact_head(ef),
            "force": self.force_head(ef).view(-1, 2, 3),
            "jacobian": self.jacobian_head(e).view(-1, 2, state.QD_DIM, 3),
        }


def count_parameters(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters() if p.requires_grad)
