"""Training objectives, chosen by ``trainer.loss.form``: ``authors`` (default, the authors' ``main.py``),
``paper`` (eq. 11-13 of the paper, weights omega_1..omega_8) or ``quamo`` (QuaMo's, :func:`quamo_loss`).

``authors`` -- summed over frames 1..T-1, averaged over the batch, L1 sums throughout::

    L = s (l1 L_p(q_f) + l2 L_t(q_f) + l3 L_p(q_pred) + l4 L_t(q_pred) + l5 BCE(contacts) + l6 [epoch > warm-up] L_v)

L_p: L1 over the root-relative keypoints (25 x 3); L_t: L1 of the root translation; L_v: L1 between
the per-keypoint L1 movements of the root-relative output and of the ground truth from frame to
frame; (l1..l6) = (0.5, 5, 0.5, 5, 0.5, 1.0), s = 1.6 (``authors_weights``, ``authors_scale``). Rows
without a Kalman filter (PD only) have no prediction terms and their velocity term is always on, as
in the authors' PD loop. ``tracking_t_term``: what L_t covers for those rows -- ``state`` (default, the authors'
PD-only branch: the L1 of the whole 67-value state q against the ground truth's, joint angles and root
rotation included) or ``root`` (the root translation, as the fusing rows; ours before issue 28).

``paper``:

All terms sum over joints / coordinates and average over batch and frames 1..T-1 (frame 0 is given)::

    L = w1 L_p(q_{t+1|t+1}) + w2 L_q(q_{t+1|t+1}) + w3 L_p(q_{t+1|t}) + w4 L_q(q_{t+1|t})
        + w5 BCE(contacts) + w6 |qdd_t - qdd_{t-1}| + w7 | |dq_gt| - |dq| | + w8 rho |dp_foot|

L_p: sum over the 26 keypoints of the Euclidean distance (m); L_q: sum of absolute tangent differences
(``state.difference``: metres / radians, the root rotation as a rotation vector).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from osdbench.core import state
from osdbench.core.skeleton import EVAL_KEYPOINTS, FOOT_KEYPOINTS


def _lp(p, p_gt):
    return (p - p_gt).norm(dim=-1).sum(-1)[:, 1:].mean()


def _lq(q, q_gt):
    return state.difference(q, q_gt).abs().sum(-1)[:, 1:].mean()


def _root_relative(p):
    return (p - p[..., :1, :])[..., 1:, :]


def _sequence_sums(x: torch.Tensor) -> torch.Tensor:
    """(B, ...) -> (B,): the sum over everything but the batch."""
    return x.flatten(1).sum(1)


def observation_sequence_weights(batch: dict, fk, w) -> torch.Tensor:
    """(B,) weights, mean 1 over the batch, each inversely proportional to the loss the sequence's own
    observation scores (``trainer.loss.sequence_weight: observation``): the objective becomes each sequence's
    loss relative to its input's, so a nearly clean sequence weighs as much as a noisy one and a gain that
    only suits noisy input costs as much as it gains there. The observation's loss is the filtered terms'
    (keypoints and root translation, ``authors_weights`` 1-2) with the observation in place of the output;
    below ``sequence_weight_floor`` times the batch's mean it counts as that floor. No gradient."""
    obs, q_gt = batch["observation"][:, 1:], batch["q"][:, 1:]
    lw = [float(x) for x in w.authors_weights]
    with torch.no_grad():
        p_obs = _root_relative(fk(batch["observation"]))[:, 1:]
        p_gt = _root_relative(batch["keypoints"])[:, 1:]
        err = (lw[0] * _sequence_sums((p_obs - p_gt).abs())
               + lw[1] * _sequence_sums((obs[..., state.ROOT_POS] - q_gt[..., state.ROOT_POS]).abs()))
        err = err.clamp_min(float(w.sequence_weight_floor) * err.mean())
        inv = 1.0 / err
        return inv / inv.mean()


def authors_loss(out: dict, batch: dict, fk, w, epoch: int, warmup_epochs: int):
    """The authors' objective (module docstring); (total, per-term dict of unweighted values). With
    ``trainer.loss.sequence_weight: observation`` each sequence's terms are weighted by
    :func:`observation_sequence_weights` in the total (the reported terms stay unweighted)."""
    q_gt, p_gt = batch["q"][:, 1:], batch["keypoints"]
    b = q_gt.shape[0]
    p_f = _root_relative(fk(out["q"]))
    p_gt_ra = _root_relative(p_gt)
    fused = out.get("k_diag") is not None
    t_part = state.ROOT_POS if fused or w["tracking_t_term"] == "root" else slice(None)
    # |differences| whose sums over everything / batch are the authors' nn.L1Loss(reduction="sum") / batch
    diffs = {
        "p_filtered": (p_f[:, 1:] - p_gt_ra[:, 1:]).abs(),
        "t_filtered": (out["q"][:, 1:, t_part] - q_gt[..., t_part]).abs(),
        "contact": F.binary_cross_entropy_with_logits(out["contact_logit"][:, 1:], batch["contacts"][:, 1:],
                                                      reduction="none"),
        "velocity": ((p_f[:, 1:] - p_f[:, :-1]).abs().sum(-1)
                     - (p_gt_ra[:, 1:] - p_gt_ra[:, :-1]).abs().sum(-1)).abs(),
    }
    lw = [float(x) for x in w.authors_weights]
    weights = {"p_filtered": lw[0], "t_filtered": lw[1], "contact": lw[4],
               "velocity": lw[5] if (not fused or epoch > warmup_epochs) else 0.0}
    if fused:
        p_p = _root_relative(fk(out["q_pred"]))
        diffs["p_predicted"] = (p_p[:, 1:] - p_gt_ra[:, 1:]).abs()
        diffs["t_predicted"] = (out["q_pred"][:, 1:, state.ROOT_POS] - q_gt[..., state.ROOT_POS]).abs()
        weights.update(p_predicted=lw[2], t_predicted=lw[3])
    terms = {k: d.sum() / b for k, d in diffs.items()}
    if str(w.get("sequence_weight", "none")) == "observation":
        seq_w = observation_sequence_weights(batch, fk, w)
        value = {k: (seq_w * _sequence_sums(d)).mean() for k, d in diffs.items()}
    else:
        value = terms
    total = float(w.authors_scale) * sum(weights[k] * value[k] for k in terms)
    return total, terms


def _second_difference(x: torch.Tensor) -> torch.Tensor:
    """(B, T, ...) -> (B, T - 2, ...): x_{t-1} - 2 x_t + x_{t+1}."""
    return x[:, :-2] - 2 * x[:, 1:-1] + x[:, 2:]


def quamo_frame_terms(keypoints: torch.Tensor, root: torch.Tensor, keypoints_gt: torch.Tensor) -> dict:
    """QuaMo's per-frame terms for keypoints (B, ..., 26, 3) and root positions (B, ..., 3) against the
    ground-truth keypoints (B, ..., 26, 3): ``translation`` (L1 of the root against the root keypoint) and
    ``pose`` (L1 of the root-relative scored keypoints, ``EVAL_KEYPOINTS``), each a sum over x, y, z
    averaged over everything else; plus (underscored) what the smoothness terms difference."""
    p = keypoints[..., list(EVAL_KEYPOINTS), :]
    p_gt = keypoints_gt[..., list(EVAL_KEYPOINTS), :]
    p_ra, p_gt_ra = p - p[..., :1, :], p_gt - p_gt[..., :1, :]
    m_gt = keypoints_gt[..., 0, :]
    return {"translation": _l1_mean(root, m_gt), "pose": _l1_mean(p_ra, p_gt_ra),
            "_p": p_ra, "_p_gt": p_gt_ra, "_m": root, "_m_gt": m_gt}


def _l1_mean(x, y):
    return (x - y).abs().sum(-1).mean()


def quamo_frame_loss(keypoints: torch.Tensor, root: torch.Tensor, keypoints_gt: torch.Tensor, w
                     ) -> tuple[torch.Tensor, dict]:
    """The warm-up epochs' loss of one frame, w1 L_t + w2 L_p (:func:`quamo_loss`): keypoints (B, 26, 3),
    root (B, 3), ground-truth keypoints (B, 26, 3)."""
    terms = {k: v for k, v in quamo_frame_terms(keypoints, root, keypoints_gt).items() if not k.startswith("_")}
    wt = [float(x) for x in w.quamo_weights]
    return wt[0] * terms["translation"] + wt[1] * terms["pose"], terms


def quamo_loss(out: dict, batch: dict, w):
    """QuaMo's objective after its warm-up (the authors' ``main_h36m.py``), means over batch, frames (0..T-1:
    the start is learned too) and joints of L1 sums over x, y, z::

        L = w1 L_t + w2 L_p + w3 L_t'' + w4 L_p''

    L_t: the root translation against the ground truth's root keypoint; L_p: the root-relative scored
    keypoints (``EVAL_KEYPOINTS``, the 17 of theirs); '': the same of the second differences in time
    (smoothness). (w1..w4) = ``quamo_weights`` (authors: 0.1, 1, 0.1, 1). ``out``: the rollout's keypoints
    (B, T, 26, 3) (from the rotations). In the warm-up epochs the optimizer steps every
    frame on :func:`quamo_frame_loss` instead (``OSDModule``), as theirs. Their 2D reprojection and shape
    terms have no counterpart here (no camera; the subject's bones are given): docs/decisions.md."""
    # the root keypoint is the root position (not read from q: its Euler angles' gradient is singular)
    f = quamo_frame_terms(out["keypoints"], out["keypoints"][..., 0, :], batch["keypoints"])
    terms = {"translation": f["translation"], "pose": f["pose"],
             "translation_smooth": _l1_mean(_second_difference(f["_m"]), _second_difference(f["_m_gt"])),
             "pose_smooth": _l1_mean(_second_difference(f["_p"]), _second_difference(f["_p_gt"]))}
    wt = [float(x) for x in w.quamo_weights]
    total = sum(c * terms[k] for c, k in zip(wt, ("translation", "pose", "translation_smooth", "pose_smooth")))
    return total, terms


def osdcap_loss(out: dict, batch: dict, fk, w, dt: float = 1.0, epoch: int = 0,
                warmup_epochs: int = 0) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """out: rollout dict (q, q_pred (B, T, 67), qdd (B, T, 66), contact_logit (B, T, 2));
    batch: q, keypoints, contacts. Returns (total, per-term dict of unweighted values)."""
    form = str(w["form"])  # (trainer.loss.form, checked by the schema)
    if form == "authors":
        return authors_loss(out, batch, fk, w, epoch, warmup_epochs)
    if form == "quamo":
        return quamo_loss(out, batch, w)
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
        * (dt * dt if w["acc_per_frame"] else 1.0),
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
