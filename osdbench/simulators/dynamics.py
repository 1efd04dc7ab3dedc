"""Dynamics models (``configs/dynamics/``): ``none``, ``pd`` (meta-PD, eq. 7 + forward dynamics eq. 1) and
``pd_inertia_bias`` (adds the learned symmetric bias M^b to M^-1, eq. 9).

The network heads (PD gains, inertia bias, contacts, forces, Jacobian) live in OSDNet; a dynamics model
owns the physics, each part built from its own section of ``configs/dynamics/pd.yaml``:

==================  ===========================================  ====================================
section             part                                         module
==================  ===========================================  ====================================
``control``         force law (authors / prescribed / torque)    ``force_laws.py``
``gains``           learnable gain ceilings, kp, kd              ``pd_gains.py``
``contacts``        contact Jacobians, forces (eq. 8)            ``contacts.py``
``integration``     prediction, sub-steps, velocity (eq. 4, 10)  ``integration.py``
``priors``          M, h, COM, (M + eps I)^-1 from Pinocchio     ``priors.py``
==================  ===========================================  ====================================
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench.core import state
from osdbench.plumbing.registry import DYNAMICS

from .character import Character
from .contacts import ContactModel
from .force_laws import make_force_law
from .integration import SubstepIntegrator
from .pd_gains import PDGains
from .priors import RigidBodyPriors


@DYNAMICS.register("none")
class NoDynamics(nn.Module):
    """Kinematics-only rows: no simulation."""

    simulates = False
    drives_loop = False
    inertia_bias = False

    def __init__(self, name: str):
        super().__init__()
        self.name = name


@DYNAMICS.register("pd")
class PDDynamics(nn.Module):
    """Meta-PD controller and forward dynamics on the proxy character (B batched sequences per call).

    ``requires``: what the system provides besides the YAML (the character's inertia convention, from the
    root config's ``character.inertia``, ``character.urdf``: a URDF of the authors' structure whose bodies replace
    the proxy's, or None, and ``character.frame``: the body frame and Euler axes of the loop's state).
    """

    simulates = True
    drives_loop = False  # the system runs the loop (OSDSystem); dynamics=quamo owns its own
    requires = ("character_inertia", "character_urdf", "character_frame")

    def __init__(self, name: str, inertia_bias: bool, control: dict, gains: dict, contacts: dict,
                 integration: dict, priors: dict, character_inertia: str, character_urdf: str | None,
                 character_frame: str):
        super().__init__()
        self.name = name
        self.inertia_bias = bool(inertia_bias)
        self.character = Character(inertia=character_inertia, urdf=character_urdf, frame=character_frame)
        self.total_mass = self.character.total_mass
        control = dict(control)
        #: what the PD's damping pulls the velocity toward: ``absolute`` (zero, the authors' -kd qd),
        #: ``relative`` (the target's own velocity, -kd (qd - qd_target)) or ``relative_root`` (the root's six
        #: coordinates relative, the joints absolute)
        self.damping = str(control.pop("damping"))
        self.law = make_force_law(**control, total_mass=self.total_mass,
                                  mass_regularization=priors["mass_regularization"])
        self.gains = PDGains(**gains)
        self.contacts = ContactModel(**contacts, compensate_double_support=self.law.compensates_double_support)
        self.integrator = SubstepIntegrator(**integration)
        self.priors = RigidBodyPriors(self.character, **priors, with_inverse=self.law.needs_inverse)

    @property
    def force_per_unit_mass(self) -> bool:
        """The network's foot forces are accelerations (scaled by the mass inside the clamp): the authors' law."""
        return self.law.force_per_unit_mass

    def damping_reference(self, q_target: torch.Tensor, q_target_prev: torch.Tensor, dt: float):
        """The velocity (B, 66) the damping pulls toward for a PD target moving from ``q_target_prev`` to
        ``q_target`` (B, 67) over the frame: None with ``control.damping: absolute`` (the authors' -kd qd: a
        body moving at v keeps a standing error kd v / kp behind its target), the target's velocity with
        ``relative`` (-kd (qd - qd_target): no standing error at a constant velocity), and with ``relative_root``
        the target's velocity on the root's six coordinates and zero on the joints.

        In a fusing row the target is the filtered state and the PD starts at the prediction, so at a constant
        velocity V the next prediction moves at a / (1 + a) V with absolute damping (a = kp dt / kd per unit
        mass) and at V with relative damping (``tests/test_dynamics_parts.py``, docs/results.md)."""
        if self.damping == "absolute":
            return None
        reference = state.difference(q_target, q_target_prev) / dt
        if self.damping == "relative_root":
            reference = state.with_root_velocity_only(reference)
        return reference

    def velocity_update(self, q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt: float, end_pose: bool = True,
                        m_inv=None, qd_ref=None):
        """One frame's sub-steps under this model's force law (:meth:`SubstepIntegrator.velocity_update`)."""
        return self.integrator.velocity_update(self.law, q_start, q_target, qd, kp, kd, m, h, lam, m_bias, dt,
                                               end_pose=end_pose, m_inv=m_inv, qd_ref=qd_ref)


# ``pd_inertia_bias`` is ``pd`` with ``inertia_bias: true`` in its YAML (OSDNet then has the inertia-bias head)
DYNAMICS.register("pd_inertia_bias")(PDDynamics)
# ``pd_mass_scaled`` is ``pd_inertia_bias`` with the support at the centre of mass and the PD force M(q) a
DYNAMICS.register("pd_mass_scaled")(PDDynamics)
