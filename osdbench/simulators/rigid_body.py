"""Rigid-body priors from Pinocchio, batched, in our state layout.

Every function takes a :class:`~osdbench.simulators.character.Character` and batches ``(B, 67)``
configurations (numpy or torch, any float dtype; computed in float64) and returns numpy float64:

* ``mass_matrix(char, q) -> (B, 66, 66)``               M(q) in our coordinates (``T^T M_pin T``)
* ``nonlinear_effects(char, q, qd) -> (B, 66)``         h(q, qd) so that ``M qdd + h = tau``
* ``gravity(char, q) -> (B, 66)``                       h(q, 0)
* ``center_of_mass(char, q) -> (B, 3)``
* ``contact_jacobians(char, q) -> (B, 2, 3, 3, 66)``    (foot, point, xyz, dof), world-aligned linear
* ``keypoint_positions(char, q) -> (B, 26, 3)``         frame placements (the FK oracle)

Pinocchio's free-flyer uses a LOCAL root velocity; our qd is world-frame. The conversions are all in
``osdbench.core.state`` (``matrix_from_pinocchio`` etc.). Pinocchio itself is called once per sample (one
C++ call per algorithm); ``PriorsPool`` is the batched hot path the dynamics use (one ``Data`` per thread).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pinocchio as pin

from osdbench.core import state
from osdbench.core.skeleton import CONTACT_KEYPOINTS

from .character import Character


def _np(x) -> np.ndarray:
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    x = np.asarray(x, dtype=np.float64)
    return x.reshape(-1, x.shape[-1])


def _batched(q, qd=None):
    q = _np(q)
    if qd is None:
        return q, None
    qd = _np(qd)
    if qd.shape[0] != q.shape[0]:
        raise ValueError(f"q has batch {q.shape[0]} but qd has batch {qd.shape[0]}")
    return q, qd


def pinocchio_mass_matrix(char: Character, q_pin: np.ndarray, data: pin.Data | None = None) -> np.ndarray:
    """M in Pinocchio's coordinates for one Pinocchio configuration (67,), full symmetric (66, 66)."""
    data = data or char.data
    m = pin.crba(char.model, data, q_pin).copy()
    return np.triu(m) + np.triu(m, 1).T


def mass_matrix(char: Character, q, angular: str = "world") -> np.ndarray:
    """M(q) (B, 66, 66) in our coordinates, symmetric positive definite (``angular``: the frame of qd's root
    angular velocity, ``state.ROOT_ANGULAR_FRAMES``)."""
    q, _ = _batched(q)
    q_pin = state.to_pinocchio_q(q)
    m_pin = np.stack([pinocchio_mass_matrix(char, qp) for qp in q_pin])
    return state.matrix_from_pinocchio(q, m_pin, angular=angular)


def nonlinear_effects(char: Character, q, qd, angular: str = "world") -> np.ndarray:
    """h(q, qd) (B, 66): Coriolis, centrifugal and gravity in our coordinates, ``M qdd + h = tau``.

    With ``a_pin = T qdd + c`` (state.pinocchio_acceleration_offset): ``h = T^T rnea(q, v_pin, c)``.
    """
    q, qd = _batched(q, qd)
    q_pin = state.to_pinocchio_q(q)
    v_pin = state.to_pinocchio_v(q, qd, angular=angular)
    c = state.pinocchio_acceleration_offset(v_pin)
    h_pin = np.stack([pin.rnea(char.model, char.data, qp, vp, cp).copy() for qp, vp, cp in zip(q_pin, v_pin, c)])
    return state.force_from_pinocchio(q, h_pin, angular=angular)


def gravity(char: Character, q, angular: str = "world") -> np.ndarray:
    """Generalized gravity h(q, 0) (B, 66) in our coordinates."""
    q, _ = _batched(q)
    q_pin = state.to_pinocchio_q(q)
    g_pin = np.stack([pin.computeGeneralizedGravity(char.model, char.data, qp).copy() for qp in q_pin])
    return state.force_from_pinocchio(q, g_pin, angular=angular)


def center_of_mass(char: Character, q) -> np.ndarray:
    """(B, 3) world centre of mass."""
    q, _ = _batched(q)
    return np.stack([pin.centerOfMass(char.model, char.data, qp).copy() for qp in state.to_pinocchio_q(q)])


def keypoint_positions(char: Character, q) -> np.ndarray:
    """(B, 26, 3) world positions of the keypoint frames (Pinocchio forward kinematics)."""
    q, _ = _batched(q)
    out = np.empty((q.shape[0], len(char.keypoint_frame_ids), 3))
    for b, qp in enumerate(state.to_pinocchio_q(q)):
        pin.framesForwardKinematics(char.model, char.data, qp)
        out[b] = [char.data.oMf[f].translation for f in char.keypoint_frame_ids]
    return out


def contact_jacobians(char: Character, q) -> np.ndarray:
    """(B, 2, 3, 3, 66): linear Jacobians (world-aligned) of the 3 contact points of each foot w.r.t. our qd."""
    q, _ = _batched(q)
    ids = [[char.keypoint_frame_ids[k] for k in foot] for foot in CONTACT_KEYPOINTS]
    out = np.empty((q.shape[0], 2, 3, 3, state.QD_DIM))
    for b, qp in enumerate(state.to_pinocchio_q(q)):
        pin.computeJointJacobians(char.model, char.data, qp)
        pin.updateFramePlacements(char.model, char.data)
        for f, foot in enumerate(ids):
            for p, fid in enumerate(foot):
                out[b, f, p] = pin.getFrameJacobian(
                    char.model, char.data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
    return state.jacobian_from_pinocchio(q[:, None, None], out)


def _mirror_upper(m: np.ndarray) -> None:
    """(..., n, n) in place: the lower triangle from the upper (Pinocchio builds that fill only the upper)."""
    m[...] = np.triu(m) + np.swapaxes(np.triu(m, 1), -1, -2)


class PriorsPool:
    """M(q) and h(q, qd) for a batch, spread over ``n_threads`` threads (one Pinocchio Data each).

    The hot path: two C++ calls per sample (``crba``, ``rnea``) written straight into preallocated
    arrays, the frame conversions applied blockwise to the whole batch (``osdbench.core.state``). Pinocchio
    4.1's Python bindings keep the GIL during ``crba`` (measured: a thread running ``crba`` and one
    running torch matmuls take the sum of their times), so ``n_threads > 1`` does not run in parallel and
    is slower (``osdbench bench``, rows ``priors_M_h/threads2``); the default is 1.

    ``inverse_regularization`` = eps (not None): :meth:`priors` also returns ``(M + eps I)^-1``, from
    Pinocchio's ``computeMinverse`` on a copy of the model whose armature is eps on every dof (the armature
    adds eps I to Pinocchio's M; with T orthonormal, ``T^T (M_pin + eps I) T = M + eps I`` in our
    coordinates, and its inverse converts like M). One C++ call in float64 per sample, instead of a
    Cholesky factorisation and inverse in torch (19 us against 44 us a sample on one Xeon core).
    """

    def __init__(self, char: Character, n_threads: int = 1, inverse_regularization: float | None = None,
                 root_angular_velocity: str = "world"):
        if root_angular_velocity not in state.ROOT_ANGULAR_FRAMES:
            raise ValueError(f"dynamics.priors.root_angular_velocity must be one of "
                             f"{', '.join(state.ROOT_ANGULAR_FRAMES)}, got {root_angular_velocity!r}")
        self.char = char
        self.angular = root_angular_velocity
        self.n_threads = max(1, int(n_threads))
        self._datas = [char.model.createData() for _ in range(self.n_threads)]
        self._pool = ThreadPoolExecutor(self.n_threads) if self.n_threads > 1 else None
        # Pinocchio 4's Python crba returns the full symmetric matrix; older builds fill the upper triangle
        q0 = pin.neutral(char.model)
        q0[7:] = 0.3
        m0 = pin.crba(char.model, self._datas[0], q0)
        self._crba_full = bool(np.allclose(m0, m0.T))
        self.inverse_regularization = inverse_regularization
        self._inv_model = self._inv_datas = None
        if inverse_regularization is not None:
            self._inv_model = pin.Model(char.model)
            self._inv_model.armature = np.full(char.model.nv, float(inverse_regularization))
            self._inv_datas = [self._inv_model.createData() for _ in range(self.n_threads)]
            mi0 = pin.computeMinverse(self._inv_model, self._inv_datas[0], q0)
            self._minv_full = bool(np.allclose(mi0, mi0.T))

    def _work(self, i: int, q_pin, v_pin, c, m_out, h_out, com_out, minv_out, lo: int, hi: int):
        model, data = self.char.model, self._datas[i]
        crba, rnea = pin.crba, pin.rnea
        ycrb = data.Ycrb
        for b in range(lo, hi):
            m_out[b] = crba(model, data, q_pin[b])
            # the composite inertia of the whole tree below the root joint, in the root frame (LOCAL crba)
            com_out[b] = ycrb[1].lever
            h_out[b] = rnea(model, data, q_pin[b], v_pin[b], c[b])
        if minv_out is not None:
            inv_model, inv_data, minverse = self._inv_model, self._inv_datas[i], pin.computeMinverse
            for b in range(lo, hi):
                minv_out[b] = minverse(inv_model, inv_data, q_pin[b])
            if not self._minv_full:
                _mirror_upper(minv_out[lo:hi])
        if not self._crba_full:
            _mirror_upper(m_out[lo:hi])

    def mass_and_bias(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """(M (B, 66, 66), h (B, 66)) in our coordinates."""
        m, h, _ = self.mass_bias_and_com(q, qd)
        return m, h

    def mass_bias_and_com(self, q, qd) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(M (B, 66, 66), h (B, 66), world centre of mass (B, 3)) in our coordinates; the centre of mass
        comes from the same ``crba`` pass (its composite inertia), at no extra Pinocchio call."""
        return self.priors(q, qd, inverse=False)[:3]

    def priors(self, q, qd, inverse: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """:meth:`mass_bias_and_com` and ``(M + eps I)^-1`` (B, 66, 66) (None when the pool was built
        without ``inverse_regularization``, or ``inverse`` is false)."""
        q, qd = _batched(q, qd)
        n = q.shape[0]
        r = state.root_rotation_np(q)
        q_pin = state.to_pinocchio_q(q)
        v_pin = state.to_pinocchio_v(q, qd, r, angular=self.angular)
        c = state.pinocchio_acceleration_offset(v_pin)
        m_pin = np.empty((n, state.QD_DIM, state.QD_DIM))
        h_pin = np.empty((n, state.QD_DIM))
        com_root = np.empty((n, 3))
        minv_pin = np.empty((n, state.QD_DIM, state.QD_DIM)) if inverse and self._inv_model is not None else None
        if self._pool is None or n < 2 * self.n_threads:
            self._work(0, q_pin, v_pin, c, m_pin, h_pin, com_root, minv_pin, 0, n)
        else:
            bounds = np.linspace(0, n, self.n_threads + 1).astype(int)
            futs = [self._pool.submit(self._work, i, q_pin, v_pin, c, m_pin, h_pin, com_root, minv_pin,
                                      bounds[i], bounds[i + 1])
                    for i in range(self.n_threads)]
            for f in futs:
                f.result()
        com = q[:, state.ROOT_POS] + np.einsum("bij,bj->bi", r, com_root)
        a = self.angular
        m_inv = None if minv_pin is None else state.matrix_from_pinocchio(q, minv_pin, r, out=minv_pin, angular=a)
        return (state.matrix_from_pinocchio(q, m_pin, r, out=m_pin, angular=a),
                state.force_from_pinocchio(q, h_pin, r, angular=a), com, m_inv)
