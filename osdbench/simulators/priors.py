"""The rigid-body priors one step reads from Pinocchio: M(q), h(q, s qd), the centre of mass and
(M + eps I)^-1, as detached tensors (opaque to torch.compile).

Configured by ``dynamics.priors``: ``mass_regularization`` (eps; the authors invert M as is: 0),
``bias_velocity_scale`` (s: the authors evaluate Coriolis and centrifugal terms at 0.1 qd),
``root_angular_velocity`` (how M and h read qd's root angular velocity: ``body``, as RBDL's floating base
reads it in the authors' loop, or ``world``, as the loop integrates it; ``state.ROOT_ANGULAR_FRAMES``) and
``threads`` for the Pinocchio pool.
"""

from __future__ import annotations

import numpy as np
import torch

from .character import Character
from .rigid_body import PriorsPool

_NUMPY_DTYPES = {torch.float32: np.float32, torch.float64: np.float64, torch.float16: np.float16}


def _host_float64(x: torch.Tensor) -> np.ndarray:
    """A tensor as a float64 numpy array on the host (on a CPU: a numpy cast of a view, no torch op)."""
    x = x.detach()
    if x.device.type == "cpu" and x.dtype in _NUMPY_DTYPES:
        return x.numpy().astype(np.float64)
    return x.to("cpu", torch.float64).numpy()


class RigidBodyPriors:
    """Pinocchio's terms for a batch of states; ``with_inverse``: also (M + eps I)^-1 (the force laws that
    apply the full inverse)."""

    def __init__(self, character: Character, mass_regularization: float, bias_velocity_scale: float,
                 root_angular_velocity: str, threads: int, with_inverse: bool):
        self.character = character
        self.eps = float(mass_regularization)
        self.bias_velocity_scale = float(bias_velocity_scale)
        self.root_angular_velocity = str(root_angular_velocity)
        self.pool = PriorsPool(character, n_threads=threads, inverse_regularization=self.eps if with_inverse else None,
                               root_angular_velocity=self.root_angular_velocity)

    @torch.compiler.disable
    def host_state(self, q: torch.Tensor, qd: torch.Tensor):
        """(q (B, 67), qd (B, 66)) as float64 numpy on the host, with q's dtype and device: the one
        device-to-host copy per step (on a GPU it waits for the kernels that produced q and qd)."""
        return _host_float64(q), _host_float64(qd), q.dtype, q.device

    @torch.compiler.disable
    def mass_and_bias(self, host) -> tuple[torch.Tensor, torch.Tensor]:
        """M (B, 66, 66) and h (B, 66) for a :meth:`host_state`, as detached tensors like q."""
        return _to_torch(self.pool.priors(host[0], host[1] * self.bias_velocity_scale, inverse=False)[:2], host)

    @torch.compiler.disable
    def step(self, host) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """What one step needs, from one pass: M (B, 66, 66), h (B, 66), the world centre of mass (B, 3) and
        ``(M + eps I)^-1`` (B, 66, 66) (None without ``with_inverse``), as detached tensors like q.

        Pure CPU work: called after the step's network kernels are queued, it overlaps them on a GPU.
        """
        m, h, com, m_inv = self.pool.priors(host[0], host[1] * self.bias_velocity_scale)
        return (*_to_torch((m, h, com), host), None if m_inv is None else _to_torch((m_inv,), host)[0])


def _to_torch(arrays, host) -> tuple[torch.Tensor, ...]:
    # the cast in numpy where numpy has the dtype (no torch op on a CPU), then to the device if needed
    dtype, device = host[2], host[3]
    np_dtype = _NUMPY_DTYPES.get(dtype)
    if np_dtype is None:
        return tuple(torch.from_numpy(x).to(device=device, dtype=dtype) for x in arrays)
    return tuple(torch.from_numpy(x.astype(np_dtype, copy=False)).to(device) for x in arrays)
