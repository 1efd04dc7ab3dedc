"""OSDNet as the authors built it (``common/networks.py``): ``model.heads: authors``.

Trunk: ``n_layers`` x (Linear -> LayerNorm -> LeakyReLU) of width ``hidden``, **one LayerNorm shared** by the
layers. Each head first maps the trunk's output to ``head_width`` (Linear -> LeakyReLU), then::

    kp, kd (raw)     Linear(head_width -> 66) each                 (the gains: dynamics.gains, temperature 0.5)
    inertia bias     Linear(head_width -> 66^2) = m, M^b = m + m^T  (weights and bias 1e-5 noise; unscaled)
    contacts         [., contact input (73)] -> Linear, tanh -> Linear, LayerNorm, tanh -> Linear(-> 2)
    foot forces      [., contact input (73)] -> Linear, LeakyReLU -> Linear (Kaiming), LayerNorm, LeakyReLU
                     -> Linear(-> 6), the vertical biases 9.81 (m/s^2: the authors' force law scales by the mass)
    Jacobians        Linear(head_width -> 2 x 63 x 3) (1e-5 noise); the root-translation rows are the
                     identity outside the head (``dynamics.contacts.jacobian: authors``)

The contact and force heads share their LayerNorm. The contact input is :func:`features.authors_contact_input`.
Its linear layers are ``RolloutLinear`` (``osdbench/speed/``: the same product, the weight gradient summed over a
rollout's frames at once). Outputs are :class:`~osdbench.method.model.OSDNet`'s dict, so the loop reads either
network the same way; the contact logit is before the temperature (``model.contact_temperature``).
``tools/authors_parity.py`` maps their trained or untrained parameters onto this module one to one
(:data:`AUTHORS_PARAMETERS`).
"""

from __future__ import annotations

from itertools import islice

import torch
from torch import nn

from osdbench.core import state
from osdbench.core.features import AUTHORS_CONTACT_INPUT
from osdbench.speed.rollout_linear import RolloutLinear

#: our parameter -> theirs (``common/networks.py``'s OSDNet), for the parity tool
AUTHORS_PARAMETERS = {
    "norm.weight": "norm_hid.weight", "norm.bias": "norm_hid.bias",
    "pd_hidden.weight": "hid_2out_p.weight", "pd_hidden.bias": "hid_2out_p.bias",
    "kp_out.weight": "out_2p.weight", "kp_out.bias": "out_2p.bias",
    "kd_hidden.weight": "hid_2out_d.weight", "kd_hidden.bias": "hid_2out_d.bias",
    "kd_out.weight": "out_2d.weight", "kd_out.bias": "out_2d.bias",
    "inertia_hidden.weight": "hid_2out_m.weight", "inertia_hidden.bias": "hid_2out_m.bias",
    "inertia_out.weight": "out_2m.weight", "inertia_out.bias": "out_2m.bias",
    "contact_hidden.weight": "hid_2out_c.weight", "contact_hidden.bias": "hid_2out_c.bias",
    "contact_1.weight": "out_2c1.weight", "contact_1.bias": "out_2c1.bias",
    "contact_2.weight": "out_2c2.weight", "contact_2.bias": "out_2c2.bias",
    "contact_3.weight": "out_2c3.weight", "contact_3.bias": "out_2c3.bias",
    "force_hidden.weight": "hid_2out_f.weight", "force_hidden.bias": "hid_2out_f.bias",
    "force_1.weight": "out_2f1.weight", "force_1.bias": "out_2f1.bias",
    "force_2.weight": "out_2f2.weight", "force_2.bias": "out_2f2.bias",
    "force_3.weight": "out_2f3.weight", "force_3.bias": "out_2f3.bias",
    "head_norm.weight": "norm_out.weight", "head_norm.bias": "norm_out.bias",
    "jacobian_hidden.weight": "hid_2out_j.weight", "jacobian_hidden.bias": "hid_2out_j.bias",
    "jacobian_out.weight": "out_2j.weight", "jacobian_out.bias": "out_2j.bias",
    **{f"trunk.{i}.{p}": f"layer{i + 1}.{p}" for i in range(3) for p in ("weight", "bias")},
}


def _noise_init(layer: nn.Linear, scale: float = 1e-5) -> None:
    """The authors' ``init_weights``: weights and bias zero plus N(0, scale^2)."""
    with torch.no_grad():
        layer.weight.copy_(scale * torch.randn_like(layer.weight))
        layer.bias.copy_(scale * torch.randn_like(layer.bias))


class AuthorsOSDNet(nn.Module):
    """The authors' OSDNet heads on a trunk of ``n_layers`` (their 3) of width ``hidden``."""


    def __init__(self, state_dim: int, hidden: int, n_layers: int, head_width: int, feed_mass_matrix: bool,
                 inertia_bias: bool):
        super().__init__()
        self.feed_mass_matrix = feed_mass_matrix
        n_in = state_dim + (state.QD_DIM ** 2 if feed_mass_matrix else 0)
        w, c_in = head_width, AUTHORS_CONTACT_INPUT
        self.trunk = nn.ModuleList([RolloutLinear(n_in if i == 0 else hidden, hidden) for i in range(n_layers)])
        self.norm = nn.LayerNorm(hidden)
        self.act, self.tanh = nn.LeakyReLU(), nn.Tanh()
        self.inertia_hidden = RolloutLinear(hidden, w) if inertia_bias else None
        self.inertia_out = RolloutLinear(w, state.QD_DIM ** 2) if inertia_bias else None
        self.pd_hidden, self.kp_out = RolloutLinear(hidden, w), RolloutLinear(w, state.QD_DIM)
        self.kd_hidden, self.kd_out = RolloutLinear(hidden, w), RolloutLinear(w, state.QD_DIM)
        self.contact_hidden = RolloutLinear(hidden, w)
        self.contact_1 = RolloutLinear(w + c_in, w)
        self.contact_2, self.contact_3 = RolloutLinear(w, w), RolloutLinear(w, 2)
        self.force_hidden = RolloutLinear(hidden, w)
        self.force_1 = RolloutLinear(w + c_in, w)
        self.force_2, self.force_3 = RolloutLinear(w, w), RolloutLinear(w, 6)
        self.jacobian_hidden = RolloutLinear(hidden, w)
        self.jacobian_out = RolloutLinear(w, 2 * (state.QD_DIM - 3) * 3)
        self.head_norm = nn.LayerNorm(w)
        with torch.no_grad():
            if self.inertia_out is not None:
                _noise_init(self.inertia_out)
            _noise_init(self.jacobian_out)
            nn.init.kaiming_uniform_(self.force_2.weight, a=0, mode="fan_in", nonlinearity="leaky_relu")
            nn.init.xavier_uniform_(self.contact_2.weight)
            self.force_3.bias[[2, 5]] = 9.81

    def symmetric_folds(self):
        return []

    def _head(self, layer: nn.Linear, e: torch.Tensor) -> torch.Tensor:
        return self.act(layer(e))

    def forward(self, x, contact_input, m=None):
        """x: the state vector (B, state_dim), contact_input (B, 73), m (B, 66, 66) (read when
        ``feed_mass_matrix``) -> OSDNet's dict (``osdbench/method/model.py``)."""
        # the mass matrix, a detached prior, as the first layer's constant tail (its input gradient skipped)
        e = self.act(self.norm(self.trunk[0](x, m.reshape(m.shape[0], -1) if self.feed_mass_matrix else None)))
        for layer in islice(self.trunk, 1, None):  # not trunk[1:]: that builds a new ModuleList per call
            e = self.act(self.norm(layer(e)))
        raw = torch.cat([self.kp_out(self._head(self.pd_hidden, e)), self.kd_out(self._head(self.kd_hidden, e))], -1)
        m_bias = None
        if self.inertia_out is not None:
            base = self.inertia_out(self._head(self.inertia_hidden, e)).view(-1, state.QD_DIM, state.QD_DIM)
            m_bias = base + base.transpose(-1, -2)
        c = self.tanh(self.contact_1(torch.cat([self._head(self.contact_hidden, e), contact_input], -1)))
        logit = self.contact_3(self.tanh(self.head_norm(self.contact_2(c))))
        f = self.act(self.force_1(torch.cat([self._head(self.force_hidden, e), contact_input], -1)))
        force = self.force_3(self.act(self.head_norm(self.force_2(f)))).view(-1, 2, 3)
        jac = self.jacobian_out(self._head(self.jacobian_hidden, e)).view(-1, 2, state.QD_DIM - 3, 3)
        return {"embedding": e, "raw_gains": raw, "m_bias": m_bias, "contact_logit": logit, "force": force,
                "jacobian": torch.nn.functional.pad(jac, (0, 0, 3, 0))}
