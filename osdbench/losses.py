"""Training objective (paper eq. 11-13), weights omega_1..omega_8 from ``trainer.loss``.

All terms sum over joints / coordinates and average over batch and frames 1..T-1 (frame 0 is given)::

    L = w1 L_p(q_{t+1|t+1}) + w2 L_q(q_{t+1|t+1}) + w3 L_p(q_{t+1|t}) + w4 L_q(q_{t+1|t})
        + w5 BCE(contacts) + w6 |qdd_t - qdd_{t-1}| + w7 | |dq_gt| - |dq| | + w8 rho |dp_foot|

L_p: sum over the 26 keypoints of the Euclidean distance (m); L_q: sum of absolute tangent differences
(``state.difference``: metres / radians, the root rotation as a rotation vector).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from osdbench import state
from osdbench.simulators.skeleton import FOOT_KEYPOINTS


def _lp(p, p_gt):
    return (p - p_gt).norm(dim=-1).sum(-1)[:, 1:].mean()


def _lq(q, q_gt):
    return state.difference(q, q_gt).abs().sum(-1)[:, 1:].mean()


def osdcap_loss(out: dict, batch: dict, fk, w, dt: float = 1.0) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """out: rollout dict (q, q_pred (B, T, 67), qdd (B, T, 66), contact_logit (B, T, 2));
    batch: q, keypoints, contacts. Returns (total, per-term dict of unweighted values)."""
    q_gt, p_gt = batch["q"], batch["keypoints"]
    p_f = fk(out["q"])
    p_p = fk(out["q_pred"])
    terms = {
        "p_filtered": _lp(p_f, p_gt),
        "q_filtered": _lq(out["q"], q_gt),
        "p_predicted": _lp(p_p, p_gt),
        "q_predicted": _lq(out["q_pred"], q_gt),
        "contact": F.binary_cross_entropy_with_logits(out["contact_logit"][:, 1:], batch["contacts"][:, 1:],
                                                      reduction="none").sum(-1).mean(),
        # with ``acc_per_frame`` the accelerations are in units per frame^2 (qdd dt^2), the unit of the Accel
        # metric; in 1/s^2 the term is ~1e2 and swamps the pose terms at the paper's weight
        "acc": (out["qdd"][:, 2:] - out["qdd"][:, 1:-1]).abs().sum(-1).mean()
        * (dt * dt if w.get("acc_per_frame", True) else 1.0),
        "vel": (state.difference(q_gt[:, 1:], q_gt[:, :-1]).abs()
                - state.difference(out["q"][:, 1:], out["q"][:, :-1]).abs()).abs().sum(-1).mean(),
        "friction": (torch.sigmoid(out["contact_logit"][:, 1:])
                     * (p_f[:, 1:, list(FOOT_KEYPOINTS)] - p_f[:, :-1, list(FOOT_KEYPOINTS)]).norm(dim=-1)
                     ).sum(-1).mean(),
    }
    weights = {"p_filtered": w.w_p_filtered, "q_filtered": w.w_q_filtered, "p_predicted": w.w_p_predicted,
               "q_predicted": w.w_q_predicted, "contact": w.w_contact, "acc": w.w_acc, "vel": w.w_vel,
               "friction": w.w_friction}
    total = sum(float(weights[k]) * v for k, v in terms.items())
    return total, terms
