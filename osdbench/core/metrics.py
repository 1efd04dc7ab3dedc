"""Evaluation metrics (docs/design.md, "Metrics"), batched torch, pure functions.

Inputs are keypoints in **metres**, world frame, z up: ``pred``/``gt`` of shape (B, T, 26, 3) (the
osdbench keypoint order); contacts (B, T, 2) in {0, 1}. Every metric returns **per-sequence** values (B,)
so that means and standard deviations can be reported; lengths are in **millimetres**.

==========  ===========================================================  ==============
name        definition                                                   unit
==========  ===========================================================  ==============
mpjpe       mean joint distance after aligning roots per frame           mm
mpjpe_g     mean joint distance in world coordinates (no alignment)      mm
mpjpe_pa    after per-frame similarity Procrustes (R, t, s)              mm
pck         % of non-root joints within 150 mm after root alignment      %
cps         area under "fraction of frames with ALL joints within theta  mm (max 300)
            after Procrustes" for theta = 1..300 mm (1 mm steps)
grp         root-joint distance in world coordinates                     mm
accel       mean norm of the difference of second differences, root      mm / frame^2
            aligned (the paper labels it mm/s^2; we report per frame^2)
gp          ground penetration: mean depth below z = 0 of the 6 foot     mm
            contact points (0 when above)
gd          the paper's equation: per frame (1/6) sum_c rho_c |z_pred -   mm
            z_gt| over the 6 foot points (rho_c: GT contact), averaged
            over frames
friction    mean movement of the foot points between frames in GT       mm / frame
            contact
velocity    mean | |dp_pred| - |dp_gt| | over joints                     mm / frame
skating     % frames where a foot in GT contact moves > 20 mm (a foot's   %
            movement: the mean of its 3 points' steps, as the authors)
foot_float  mean signed z_pred - z_gt of the foot points during GT       mm
            contact (> 0: the feet float, < 0: they sink; not a paper
            metric)
==========  ===========================================================  ==============

Metrics use the 17 Human3.6M evaluation joints; the physics metrics use the 6 foot contact points.
A window without any ground-truth contact has no GD or friction: NaN, left out of means (pandas skips
NaN), rather than a 0 that would pull the mean down.

Against the authors' code (``common/metrics.py`` and the commented rebuttal block of ``main.py``): their
friction mixes an L1 and an L2 norm and adds the two feet's movements, their velocity error compares L1
movements, and their skating counts a frame per foot; we keep the paper-text definitions above
(Euclidean norms, per point / per joint means, a frame counts once). A foot's movement for skating is the
mean of its three points' steps, as theirs (until this version: the largest of the three). GD follows the
paper's equation with the GT contact labels as rho (rows without a simulator predict no contacts). Evaluation starts at
frame 1 of each window by default (``eval_from_frame``, the authors' loop never scores the given frame 0).
"""

from __future__ import annotations

import torch

from osdbench.core.skeleton import CONTACT_KEYPOINTS, EVAL_KEYPOINTS

EVAL = list(EVAL_KEYPOINTS)
FOOT_POINTS = [k for foot in CONTACT_KEYPOINTS for k in foot]  # 6 points, left then right
MM = 1000.0

POSE_METRICS = ("mpjpe", "mpjpe_g", "mpjpe_pa", "pck", "cps", "grp", "accel")
PHYSICS_METRICS = ("gp", "gd", "friction", "velocity", "skating", "foot_float")
ALL_METRICS = POSE_METRICS + PHYSICS_METRICS
#: direction of "better" per metric, used to bold the best value in reports
HIGHER_IS_BETTER = {"pck": True, "cps": True}


def _eval(p: torch.Tensor) -> torch.Tensor:
    return p[..., EVAL, :]


def _root_aligned(p: torch.Tensor) -> torch.Tensor:
    """(..., 26, 3) -> (..., 17, 3) eval joints relative to the root keypoint."""
    return _eval(p) - p[..., :1, :]


def joint_errors(pred: torch.Tensor, gt: torch.Tensor, align: str = "root") -> torch.Tensor:
    """Per-joint distances (B, T, 17) in metres after ``align`` in {"root", "none", "procrustes"}."""
    if align == "root":
        return (_root_aligned(pred) - _root_aligned(gt)).norm(dim=-1)
    if align == "none":
        return (_eval(pred) - _eval(gt)).norm(dim=-1)
    if align == "procrustes":
        return (procrustes_align(_eval(pred), _eval(gt)) - _eval(gt)).norm(dim=-1)
    raise ValueError(f"align must be root, none or procrustes; got {align!r}")


def procrustes_align(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Similarity-align point sets x onto y, per leading index: (..., N, 3) -> (..., N, 3).

    Minimises |s R x + t - y|^2 over rotations R (det +1), scale s > 0 and translation t (Umeyama).
    """
    mx, my = x.mean(-2, keepdim=True), y.mean(-2, keepdim=True)
    xc, yc = x - mx, y - my
    cov = xc.transpose(-1, -2) @ yc  # (..., 3, 3) = sum x_i y_i^T
    u, s, vh = torch.linalg.svd(cov)
    d = torch.sign(torch.det(vh.transpose(-1, -2) @ u.transpose(-1, -2)))
    diag = torch.ones_like(s)
    diag[..., -1] = d
    rot = vh.transpose(-1, -2) @ torch.diag_embed(diag) @ u.transpose(-1, -2)  # y ~ R x
    scale = (s * diag).sum(-1) / xc.square().sum((-1, -2)).clamp_min(1e-12)
    return scale[..., None, None] * (xc @ rot.transpose(-1, -2)) + my


def mpjpe(pred, gt):
    return joint_errors(pred, gt, "root").mean((-1, -2)) * MM


def mpjpe_g(pred, gt):
    return joint_errors(pred, gt, "none").mean((-1, -2)) * MM


def mpjpe_pa(pred, gt):
    return joint_errors(pred, gt, "procrustes").mean((-1, -2)) * MM


def pck(pred, gt, threshold_mm: float = 150.0):
    err = joint_errors(pred, gt, "root")[..., 1:]  # the root is always 0 after root alignment
    return (err * MM <= threshold_mm).to(err.dtype).mean((-1, -2)) * 100.0


def cps(pred, gt, max_mm: int = 300):
    """Area under the correct-pose curve over theta = 1..max_mm (mm); a perfect method scores max_mm."""
    worst = joint_errors(pred, gt, "procrustes").amax(-1) * MM  # (B, T)
    thetas = torch.arange(1, max_mm + 1, dtype=worst.dtype, device=worst.device)
    correct = (worst[..., None] <= thetas).to(worst.dtype).mean(-2)  # (B, n_theta): fraction of frames
    return correct.sum(-1)  # 1 mm steps


def grp(pred, gt):
    return (pred[..., 0, :] - gt[..., 0, :]).norm(dim=-1).mean(-1) * MM


def _second_difference(p):
    return p[:, 2:] - 2 * p[:, 1:-1] + p[:, :-2]


def accel(pred, gt):
    a = _second_difference(_root_aligned(pred)) - _second_difference(_root_aligned(gt))
    return a.norm(dim=-1).mean((-1, -2)) * MM


def _feet(p):
    return p[..., FOOT_POINTS, :]  # (B, T, 6, 3)


def _point_contacts(contacts):
    return contacts.repeat_interleave(3, dim=-1)  # (B, T, 6): left foot's 3 points, right foot's 3


def _masked_mean(x, mask):
    return (x * mask).sum((-1, -2)) / mask.sum((-1, -2)).clamp_min(1.0)


def gp(pred, gt=None):
    depth = (-_feet(pred)[..., 2]).clamp_min(0.0)
    return depth.mean((-1, -2)) * MM


def _nan_without(values, mask):
    """values (B,) -> NaN where the window has no contact at all (mask (B, ...))."""
    return torch.where(mask.flatten(1).sum(-1) > 0, values, torch.full_like(values, float("nan")))


def gd(pred, gt, contacts):
    """Paper equation: (1/6) sum_c rho_c |dz_c| per frame, mean over frames; NaN without contact."""
    pc = _point_contacts(contacts)
    diff = (_feet(pred)[..., 2] - _feet(gt)[..., 2]).abs()
    return _nan_without((pc * diff).sum(-1).div(6.0).mean(-1) * MM, pc)


def foot_float(pred, gt, contacts):
    """Mean signed height of the foot points over the ground truth's during GT contact; NaN without contact."""
    pc = _point_contacts(contacts)
    dz = _feet(pred)[..., 2] - _feet(gt)[..., 2]
    return _nan_without(_masked_mean(dz, pc) * MM, pc)


def _foot_steps(p):
    return (_feet(p)[:, 1:] - _feet(p)[:, :-1]).norm(dim=-1)  # (B, T-1, 6)


def friction(pred, gt, contacts):
    pc = _point_contacts(contacts)
    both = pc[:, 1:] * pc[:, :-1]
    return _nan_without(_masked_mean(_foot_steps(pred), both) * MM, both)


def velocity(pred, gt):
    sp = (_eval(pred)[:, 1:] - _eval(pred)[:, :-1]).norm(dim=-1)
    sg = (_eval(gt)[:, 1:] - _eval(gt)[:, :-1]).norm(dim=-1)
    return (sp - sg).abs().mean((-1, -2)) * MM


def skating(pred, gt, contacts, threshold_mm: float = 20.0):
    both = contacts[:, 1:] * contacts[:, :-1]  # (B, T-1, 2)
    foot_move = _foot_steps(pred).reshape(*both.shape, 3).mean(-1) * MM  # (B, T-1, 2): mean of its 3 points
    skate = ((foot_move > threshold_mm).to(both.dtype) * both).amax(-1)
    return skate.mean(-1) * 100.0


def compute_metrics(pred: torch.Tensor, gt: torch.Tensor, contacts: torch.Tensor,
                    names=ALL_METRICS) -> dict[str, torch.Tensor]:
    """All metrics as per-sequence tensors (B,). pred, gt (B, T, 26, 3) metres; contacts (B, T, 2)."""
    pred = pred.double()
    gt = gt.double()
    contacts = contacts.double()
    fns = {"mpjpe": mpjpe, "mpjpe_g": mpjpe_g, "mpjpe_pa": mpjpe_pa, "pck": pck, "cps": cps, "grp": grp,
           "accel": accel, "gp": gp, "velocity": velocity}
    with_contacts = {"gd": gd, "friction": friction, "skating": skating, "foot_float": foot_float}
    out = {}
    for n in names:
        if n in fns:
            out[n] = fns[n](pred, gt)
        elif n in with_contacts:
            out[n] = with_contacts[n](pred, gt, contacts)
        else:
            raise KeyError(f"unknown metric {n!r}; valid: {', '.join(ALL_METRICS)}")
    return out
