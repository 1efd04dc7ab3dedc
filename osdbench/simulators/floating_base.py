"""A URDF body in RBDL's floating-base conventions, answered by Pinocchio.

RBDL (``rbdl.loadModel(path, floating_base=True)``, the authors' loop) puts a floating base under the URDF's
root link: a translation joint (velocity in the world frame) followed by a spherical joint (angular velocity in
the root's own frame), its quaternion's w stored after the other joints::

    q  (67) = [root xyz | quaternion x, y, z | 60 joint angles | quaternion w]      (our ``state`` layout)
    qd (66) = [root linear velocity, world | root angular velocity, root frame | 60 joint rates]

Pinocchio builds the same tree from the URDF under a composite root joint (``JointModelTranslation`` then
``JointModelSpherical``), whose configuration is [xyz, quaternion x, y, z, w] and velocity [world linear, local
angular]: RBDL's floating base joint for joint. :class:`FloatingBaseBody` answers the three calls the authors'
``get_dynamics`` makes (``CompositeRigidBodyAlgorithm``, ``NonlinearEffects``, ``CalcCenterOfMass``) for one
configuration each, in float64 numpy:

    >>> body = FloatingBaseBody("smpl_human.urdf")      # a URDF from the user's own clone
    >>> body.mass_matrix(q)          # (66, 66)  M(q)
    >>> body.nonlinear_effects(q, qd)  # (66,)  h(q, qd): the force with zero acceleration, gravity -9.81 z
    >>> body.center_of_mass(q)       # ((3,), total mass)

``tests/test_authors_frame.py`` checks it against hand cases and against a second construction (a free-flyer
model, its local linear velocity rotated into the world frame).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from osdbench.core import state

#: RBDL's default gravity as the authors set it (``humanoid.gravity = [0, 0, -9.81]``)
GRAVITY = (0.0, 0.0, -9.81)


def floating_base_joint() -> pin.JointModelComposite:
    """RBDL's floating base as one Pinocchio joint: a translation (world-frame velocity), then a spherical joint."""
    root = pin.JointModelComposite(2)
    root.addJoint(pin.JointModelTranslation())
    root.addJoint(pin.JointModelSpherical())
    return root


class FloatingBaseBody:
    """The URDF at ``path`` under RBDL's floating base (module docstring). ``q_size`` 67, ``qdot_size`` 66 for a
    body of 20 ball joints of three revolute joints each."""

    def __init__(self, path: str | Path, gravity=GRAVITY):
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no such URDF file; give the path of the URDF in your own clone")
        self.path = path
        self.model = pin.buildModelFromUrdf(str(path), floating_base_joint())
        self.model.gravity.linear = np.asarray(gravity, dtype=float)
        self.data = self.model.createData()
        self.q_size, self.qdot_size = self.model.nq, self.model.nv
        self.total_mass = float(pin.computeTotalMass(self.model))

    @property
    def joint_names(self) -> list[str]:
        """The revolute joints in the order of q's joint angles: the depth-first order of the URDF's tree as urdfdom
        lists each link's children (RBDL's URDF reader and Pinocchio's both walk it; on the authors' URDF it is
        their forward kinematics' order, which ``tools/authors_parity.py`` checks through the keypoints)."""
        return list(self.model.names[2:])

    def _q(self, q) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64).reshape(-1)
        if q.shape[0] != self.q_size:
            raise ValueError(f"{self.path}: a configuration has {self.q_size} values, got {q.shape[0]}")
        return state.to_pinocchio_q(q)

    def mass_matrix(self, q) -> np.ndarray:
        """M(q) (66, 66), symmetric (RBDL's ``CompositeRigidBodyAlgorithm``)."""
        m = pin.crba(self.model, self.data, self._q(q))
        return np.triu(m) + np.triu(m, 1).T

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """h(q, qd) (66,): Coriolis, centrifugal and gravity forces (RBDL's ``NonlinearEffects``)."""
        return pin.nonLinearEffects(self.model, self.data, self._q(q), np.asarray(qd, dtype=np.float64).reshape(-1))

    def center_of_mass(self, q) -> tuple[np.ndarray, float]:
        """The world centre of mass (3,) and the total mass (RBDL's ``CalcCenterOfMass`` returns the mass)."""
        com = pin.centerOfMass(self.model, self.data, self._q(q))
        return np.array(com), self.total_mass
