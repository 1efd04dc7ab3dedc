"""OSDNet's heads as three matrix-vector products for inference (the online tracker, evaluation).

Five heads read the trunk's embedding e (B, H): PD gains (2 x 66), contact Jacobians (2 x 66 x 3), the
inertia bias (used only as ``scale (base + base^T)``: its upper triangle, :mod:`osdbench.speed.symmetric_fold`),
and the first layers of the contact and force heads, which read ``[e, feet]``. At batch 1 each head is a
separate small kernel plus its module call, and the step is bound by their count, not by arithmetic.
Stacked, they are

    y = W_e e + b_e                                   (B, 132 + 396 + 2211 + 2 H)   one product
    z = leaky_relu(y_contact,force + W_f feet)         (B, 2 H)                      one product
    [contact_logit (2), force (6)] = W_2 z + b_2      block-diagonal (8, 2 H)       one product

exact identities up to float summation order (tested against the layers). Training keeps the layers and
their gradients; the stacked weights are cached (:class:`~osdbench.speed.symmetric_fold.ParameterCache`) and
rebuilt when a head's parameters change; under torch.compile they are read only, after
:func:`osdbench.speed.symmetric_fold.refresh`.
"""

from __future__ import annotations

import torch
from torch.nn import functional as F

from osdbench.core import state
from osdbench.speed.symmetric_fold import ParameterCache, fold_symmetrised_rows, symmetric_from_upper


def _head_parameters(net):
    mods = [net.pd_head, net.jacobian_head, net.contact_head, net.force_head]
    if net.inertia_head is not None:
        mods.append(net.inertia_head)
    return [p for m in mods for p in m.parameters()]


def _build(net) -> dict:
    """The stacked weights of ``net``'s heads (see the module docstring)."""
    hidden = net.pd_head.in_features
    c1, c2 = net.contact_head[0], net.contact_head[2]
    f1, f2 = net.force_head[0], net.force_head[2]
    rows_w = [net.pd_head.weight, net.jacobian_head.weight]
    rows_b = [net.pd_head.bias, net.jacobian_head.bias]
    if net.inertia_head is not None:
        w_u, b_u = fold_symmetrised_rows(net.inertia_head.weight, net.inertia_head.bias, state.QD_DIM)
        rows_w.append(net.inertia_bias_scale * w_u)
        rows_b.append(net.inertia_bias_scale * b_u)
    rows_w += [c1.weight[:, :hidden], f1.weight[:, :hidden]]
    rows_b += [c1.bias, f1.bias]
    second = c2.weight.new_zeros(c2.out_features + f2.out_features, c2.in_features + f2.in_features)
    second[: c2.out_features, : c2.in_features] = c2.weight
    second[c2.out_features:, c2.in_features:] = f2.weight
    slopes = {net.contact_head[1].negative_slope, net.force_head[1].negative_slope}
    if len(slopes) != 1:
        raise ValueError("fused_heads: the contact and force heads need the same LeakyReLU slope")
    return {"w_e": torch.cat(rows_w).contiguous(), "b_e": torch.cat(rows_b).contiguous(),
            "w_f": torch.cat([c1.weight[:, hidden:], f1.weight[:, hidden:]]).contiguous(),
            "w_2": second, "b_2": torch.cat([c2.bias, f2.bias]), "slope": slopes.pop(),
            "n_contact": c2.out_features}


class FusedHeads:
    """The inference path of :class:`~osdbench.method.model.OSDNet`'s heads (one per network)."""

    def __init__(self):
        self._cache = ParameterCache(_build, params=_head_parameters)

    def __call__(self, net, e: torch.Tensor, feet: torch.Tensor) -> dict:
        """e (B, H) the embedding, feet (B, 36) -> OSDNet's outputs (:meth:`~osdbench.method.model.OSDNet.forward`):
        embedding, raw_gains (B, 132), m_bias (B, 66, 66) or None, contact_logit (B, 2), force (B, 2, 3),
        jacobian (B, 2, 66, 3)."""
        w = self._cache.get(net)
        d = state.QD_DIM
        y = F.linear(e, w["w_e"], w["b_e"])
        n_pd, n_jac = 2 * d, 2 * d * 3
        n_sym = d * (d + 1) // 2 if net.inertia_head is not None else 0
        start = n_pd + n_jac + n_sym
        z = F.leaky_relu(y[:, start:] + F.linear(feet, w["w_f"]), w["slope"])
        out2 = F.linear(z, w["w_2"], w["b_2"])
        nc = w["n_contact"]
        return {
            "embedding": e,
            "raw_gains": y[:, :n_pd],
            "m_bias": symmetric_from_upper(y[:, n_pd + n_jac:start], d) if n_sym else None,
            "contact_logit": out2[:, :nc],
            "force": out2[:, nc:].view(-1, 2, 3),
            "jacobian": y[:, n_pd:n_pd + n_jac].view(-1, 2, d, 3),
        }
