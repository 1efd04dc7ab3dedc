"""Contact forces (paper eq. 8): ``lam = sum_c J_c^T rho_c f_c`` over the two feet.

Configured by ``dynamics.contacts``: where the Jacobians come from (``jacobian``, below) and the authors'
learnable double-support compensation (``grf_compensation``), which only the authors' force law applies.

``jacobian``:

* ``authors`` -- the root-translation rows are the identity (a foot force pushes the root as a force) and
  the root-rotation and joint rows (63 of 66) come from OSDNet's head, starting near zero (the authors'
  ``common/networks.py``): untrained, the ground supports the body at the root's origin (the pelvis);
* ``com`` -- as ``authors``, but the fixed part is the centre of mass's Jacobian J_com^T = M[:, :3] / m
  (the first three columns of M in our world-frame root coordinates are m J_com^T): untrained, the ground
  supports the body at its centre of mass, which cancels gravity in every row (M^-1 M[:, :3] g = the root's
  g) instead of in the root's translation only. Supported at the pelvis, gravity pulls every segment
  around it, and at the untrained gains the torso falls over the pelvis (``reports/physics_diagnosis_cmu.md``);
* ``predicted`` -- all 66 rows from the head, starting at the rest pose's exact Jacobians (ours before
  issue 28: untrained, the feet's forces also turn the root and the legs as at the rest pose);
* ``pinocchio`` -- the exact foot-point Jacobians at the current pose.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from osdbench.core.metrics import FOOT_POINTS
from osdbench.core.skeleton import FOOT_KEYPOINTS

from .character import Character
from .rigid_body import contact_jacobians

#: rows of the 6 foot points (``FOOT_POINTS``) that are each foot's ``foot`` keypoint, the rule's point
_FOOT_KEYPOINT_ROWS = [FOOT_POINTS.index(k) for k in FOOT_KEYPOINTS]


def stance_slip_velocity(feet_now: torch.Tensor, feet_next: torch.Tensor, rho: torch.Tensor, dt: float
                         ) -> torch.Tensor:
    """The horizontal velocity (B, 3; z = 0) at which the feet in contact slide over a frame: each foot's
    mean point velocity (``feet_now`` -> ``feet_next``, (B, 2, k, 3) or (B, 2k, 3), left foot first, as
    ``CONTACT_KEYPOINTS``), averaged over the feet weighted by their contact probabilities ``rho`` (B, 2), times
    the largest of them (no foot down: no slip). Subtracting it from the root's linear velocity plants them."""
    b = feet_now.shape[0]
    v = ((feet_next - feet_now) / dt).reshape(b, 2, -1, 3).mean(2)  # (B, 2, 3) per foot
    slip = _stance_weighted(v, rho)
    return torch.cat([slip[:, :2], torch.zeros_like(slip[:, 2:])], -1)


def _stance_weighted(per_foot: torch.Tensor, rho: torch.Tensor) -> torch.Tensor:
    """(B, 2, ...) values per foot -> (B, ...): their mean over the feet weighted by the contact probabilities
    ``rho`` (B, 2), times the largest of them (no foot down: 0)."""
    w = rho.clamp(0.0, 1.0).reshape(*rho.shape, *([1] * (per_foot.dim() - 2)))
    return (w * per_foot).sum(1) / w.sum(1).clamp_min(1e-6) * w.amax(1)


def foot_heights(feet: torch.Tensor, point: str) -> torch.Tensor:
    """Each foot's height (B, 2) from its contact points ``feet`` (B, 2, k, 3) or (B, 2k, 3), left foot first, as
    ``CONTACT_KEYPOINTS``: its lowest point's (``point: lowest``) or the mean of its points' (``mean``: the
    sole's middle; a foot tilted against the truth's floats its other points when its lowest is on the floor)."""
    z = feet.reshape(feet.shape[0], 2, -1, 3)[..., 2]
    if point == "lowest":
        return z.amin(-1)
    if point == "mean":
        return z.mean(-1)
    raise ValueError(f"dynamics.contacts.ground_point={point!r}: valid: lowest, mean")


def stance_height(feet: torch.Tensor, rho: torch.Tensor, point: str) -> torch.Tensor:
    """The height (B,) at which the body stands on its feet in contact: each foot's height (:func:`foot_heights`
    of ``feet`` (B, 2, k, 3) or (B, 2k, 3)), averaged over the feet weighted by their contact probabilities
    ``rho`` (B, 2), times the largest of them (no foot down: 0; the weighting of :func:`stance_slip_velocity`).
    > 0: the feet in contact float; lowering the root by it stands them on z = 0."""
    return _stance_weighted(foot_heights(feet, point), rho)


def lowest_foot_height(feet: torch.Tensor, point: str) -> torch.Tensor:
    """The height (B,) of the lower foot (:func:`foot_heights` of ``feet`` (B, 6, 3) or (B, 2, 3, 3)); with
    ``point: lowest`` the body's lowest foot point: at least one foot is taken to be down in every frame,
    whatever the contact head says (a run or a jump's flight is pulled down)."""
    return foot_heights(feet, point).amin(-1)


def rule_contact_logit(feet: torch.Tensor, feet_prev: torch.Tensor, rule) -> torch.Tensor:
    """The paper's contact rule (appendix D, the labels' rule: a foot is down when its ``foot`` keypoint is within
    ``max_height`` of the ground and moved less than ``max_move`` since the last frame) as a logit (B, 2), left
    foot first: the soft minimum of the two margins, each over its softness, so that it is positive where both
    hold. ``feet``, ``feet_prev``: the 6 foot points (B, 6, 3) now and a frame before; ``rule``: (max_height,
    max_move, height_softness, move_softness), m and m per frame (``model.contact_prior_rule``)."""
    max_height, max_move, height_soft, move_soft = (float(x) for x in rule)
    now, before = feet[:, _FOOT_KEYPOINT_ROWS], feet_prev[:, _FOOT_KEYPOINT_ROWS]  # (B, 2, 3)
    height_margin = (max_height - now[..., 2]) / height_soft
    move_margin = (max_move - (now - before).norm(dim=-1)) / move_soft
    return -torch.logaddexp(-height_margin, -move_margin)


class ContactModel(nn.Module):
    def __init__(self, jacobian: str, grf_compensation: float, compensate_double_support: bool, no_slip: bool,
                 ground: str, ground_point: str, support: str, support_floor: float):
        super().__init__()
        self.jacobian = jacobian
        if support not in ("authors", "shared"):
            raise ValueError(f"dynamics.contacts.support={support!r}: valid: authors, shared")
        #: how the contact probabilities weight the foot forces (:func:`foot_weights`): ``authors`` (rho_c f_c)
        #: or ``shared`` (the feet share the load by their probabilities, whole while any foot is down)
        self.support = str(support)
        self.support_floor = float(support_floor)
        #: how each frame's estimate is stood on the ground (its root height moved): ``none`` (the authors'
        #: loop), ``contacts`` (the feet the contact head puts down on z = 0, :func:`stance_height`) or
        #: ``lowest_foot`` (the body's lowest foot point on z = 0, :func:`lowest_foot_height`)
        self.ground = str(ground)
        #: which height of a foot those rules put on z = 0 (:func:`foot_heights`): its lowest point or the mean of
        #: its contact points
        self.ground_point = str(ground_point)
        #: the feet in contact do not slide: the root's horizontal velocity is corrected after each frame's
        #: simulation (:func:`stance_slip_velocity`); False in the authors' loop
        self.no_slip = bool(no_slip)
        self.compensate_double_support = bool(compensate_double_support)
        self.grf_compensation = nn.Parameter(torch.tensor(float(grf_compensation)),
                                             requires_grad=self.compensate_double_support)

    @property
    def starts_at_rest_pose(self) -> bool:
        """The head's bias starts at the rest pose's Jacobians (``predicted``), else near zero."""
        return self.jacobian == "predicted"

    def jacobians(self, character: Character, q: torch.Tensor, predicted: torch.Tensor,
                  m: torch.Tensor | None = None) -> torch.Tensor:
        """(B, 2, 66, 3) transposed linear foot Jacobians from the network's ``predicted`` (B, 2, 66, 3):
        those with the root-translation rows set to the identity (``authors``), those with the centre of
        mass's Jacobian in place of that identity (``com``; needs M (B, 66, 66)), those as they are
        (``predicted``), or Pinocchio's at the middle point of each foot (``pinocchio``)."""
        if self.jacobian == "authors":
            eye = torch.eye(3, dtype=predicted.dtype, device=predicted.device)
            return torch.cat([eye.expand(*predicted.shape[:2], 3, 3), predicted[:, :, 3:]], 2)
        if self.jacobian == "com":
            if m is None:
                raise ValueError("dynamics.contacts.jacobian=com reads the mass matrix: pass m (B, 66, 66)")
            return (com_jacobian_transpose(m).to(predicted).unsqueeze(1)
                    + torch.nn.functional.pad(predicted[:, :, 3:], (0, 0, 3, 0)))
        if self.jacobian == "predicted":
            return predicted
        return foot_jacobians(character, q)

    def force(self, jac: torch.Tensor, rho: torch.Tensor, force: torch.Tensor) -> torch.Tensor:
        """Generalized contact force (B, 66) from Jacobians (B, 2, 66, 3), contact probabilities (B, 2) and
        foot forces (B, 2, 3); with double-support compensation the share ``c (rho_l + rho_r)`` is removed
        when both feet are down (rho > 0.5)."""
        # sum over feet c and axes k of J[b, c, d, k] rho[b, c] f[b, c, k] (a broadcast product: at batch 1 fewer
        # dispatched ops than einsum's permute / reshape / bmm)
        weights = foot_weights(rho, self.support, self.support_floor)
        lam = (jac * (weights.unsqueeze(-1) * force).unsqueeze(-2)).sum((1, 3))
        if self.compensate_double_support:
            both = (rho > 0.5).all(-1, keepdim=True).to(lam.dtype)
            lam = lam * (1.0 - both * rho.sum(-1, keepdim=True) * self.grf_compensation.to(lam.dtype))
        return lam


def foot_weights(rho: torch.Tensor, support: str, floor: float) -> torch.Tensor:
    """The weights (B, 2) of the two feet's forces in eq. 8 from their contact probabilities rho (B, 2).

    ``authors``: rho itself. The force head starts at m g per foot, so the ground holds the body up only while
    rho_l + rho_r = 1 -- as an untrained head's 0.5 + 0.5; a head that tells contacts apart (one foot down,
    rho 0.4) carries less than the body's weight and the body falls every frame.
    ``shared``: rho_c / max(rho_l + rho_r, floor): the feet share the load by their probabilities and carry it
    whole while they sum to at least ``floor``; below it (neither foot down) the load fades to 0 with the sum.
    """
    if support == "authors":
        return rho
    return rho / rho.sum(-1, keepdim=True).clamp_min(floor)


def com_jacobian_transpose(m: torch.Tensor) -> torch.Tensor:
    """J_com^T (B, 66, 3) of the centre of mass from the mass matrix M (B, 66, 66) in our coordinates (the
    root's linear velocity world-frame): the linear momentum is M[:3] qd = m J_com qd, so J_com^T =
    M[:, :3] / m with m = M[0, 0] the total mass; its root-translation block is the identity."""
    return m[:, :, :3] / m[:, :1, :1]


@torch.compiler.disable
def foot_jacobians(character: Character, q: torch.Tensor) -> torch.Tensor:
    """(B, 2, 66, 3) transposed linear Jacobians of the two 'foot' contact points (Pinocchio)."""
    jac = contact_jacobians(character, q.detach())[:, :, 1]  # (B, 2, 3, 66): middle foot point
    return torch.as_tensor(np.swapaxes(jac, -1, -2), dtype=q.dtype, device=q.device)
