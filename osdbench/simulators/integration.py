"""Semi-implicit integration of one frame in sub-steps (paper eq. 10), configured by
``dynamics.integration``: ``substeps``, the rule for the PD error inside the frame (``substep_error``), the
form of the PD error (``pd_error``), the root-rotation integration (``quat_mode``) and the velocity clamp
(``velocity_limit``, a safety net the authors do not have).

The PD error forms (``PD_ERRORS``): ``quaternion_vector`` (the authors' ``get_pose_error``: positions and joint
angles subtract, the root rotation is the vector part of ``quat_target quat^-1`` with w >= 0, sin(a / 2) axis)
and ``rotation_vector`` (the root rotation's full rotation vector, a axis: twice the authors' for small angles).

The sub-step error rules, chosen at construction:

* ``reevaluate`` (the authors' half-steps) -- after each sub-step the pose is integrated by dt / substeps
  with the new velocity and the next PD error is taken against it. A tracking (PD-only) row starts at
  q_t and outputs the sub-steps' end pose.
* ``fixed`` -- the PD error of the start pose is kept over the frame (damping re-evaluated per sub-step).
  A tracking row starts at the prediction q_{t+1|t} and outputs it.
"""

from __future__ import annotations

import torch

from osdbench.core import state

from .force_laws import ForceLaw


class FixedError:
    name = "fixed"
    moves_pose = False

    def tracking_start(self, q: torch.Tensor, q_pred: torch.Tensor) -> torch.Tensor:
        return q_pred

    def tracking_output(self, q_end: torch.Tensor, q_pred: torch.Tensor) -> torch.Tensor:
        return q_pred


class ReevaluatedError(FixedError):
    name = "reevaluate"
    moves_pose = True

    def tracking_start(self, q, q_pred):
        return q

    def tracking_output(self, q_end, q_pred):
        return q_end


SUBSTEP_ERRORS = {"fixed": FixedError, "reevaluate": ReevaluatedError}

#: (q_target, q) (B, 67) -> the PD error (B, 66)
PD_ERRORS = {"quaternion_vector": state.product_error, "rotation_vector": state.difference}


class SubstepIntegrator:
    def __init__(self, substeps: int, substep_error: str, pd_error: str, quat_mode: str, velocity_limit: float):
        self.substeps = int(substeps)
        self.error_rule = SUBSTEP_ERRORS[substep_error]()
        if pd_error not in PD_ERRORS:
            raise ValueError(f"dynamics.integration.pd_error must be one of {', '.join(PD_ERRORS)}, got {pd_error!r}")
        self.pd_error = PD_ERRORS[pd_error]
        self.quat_mode = quat_mode
        self.velocity_limit = float(velocity_limit)

    def predict(self, q: torch.Tensor, qd: torch.Tensor, dt: float) -> torch.Tensor:
        """q_{t+1|t} = q_t (+) qd_t dt (paper eq. 4), (B, 67)."""
        return state.integrate(q, qd, dt, self.quat_mode)

    def velocity_update(self, law: ForceLaw, q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt: float,
                        end_pose: bool = True, m_inv=None, qd_ref=None):
        """New velocity (B, 66), the mean acceleration (B, 66) over the frame and the pose (B, 67) the
        sub-steps reach from ``q_start`` (``end_pose=False``: the last sub-step's pose is not integrated --
        a fusing row never reads it -- and the third value is the pose before that sub-step).

        q_start, q_target (B, 67); qd, kp, kd, h, lam (B, 66); m (B, 66, 66); m_bias (B, 66, 66) or None;
        m_inv: (M + eps I)^-1 (B, 66, 66) from the priors, or None (factorised here); qd_ref (B, 66): the
        velocity the damping pulls toward (the laws read the velocity only in their damping term, -kd qd), or
        None (toward zero, the authors').
        """
        err = self.pd_error(q_target, q_start)
        m_inv = law.inverse_inertia(m, m_bias, m_inv)  # M is fixed over the frame: invert it once
        moves = self.error_rule.moves_pose
        q_s = q_start
        qdd_sum = None
        h_step = dt / self.substeps
        for i in range(self.substeps):
            if moves and i > 0:
                err = self.pd_error(q_target, q_s)
            qdd = law.acceleration(err, qd if qd_ref is None else qd - qd_ref, kp, kd, m, h, lam, m_bias, m_inv)
            qd = (qd + qdd * h_step).clamp(-self.velocity_limit, self.velocity_limit)
            if moves and (end_pose or i < self.substeps - 1):
                q_s = state.integrate(q_s, qd, h_step, self.quat_mode)
            qdd_sum = qdd if qdd_sum is None else qdd_sum + qdd
        return qd, qdd_sum / self.substeps, q_s
