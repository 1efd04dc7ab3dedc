"""The filter interface: one small class per filter, registered by name.

A filter plays up to two roles in a row of the ablation tables (docs/design.md, "Rows"):

* **pre-filter** of the observation, ``preprocess(obs) -> obs'`` on (B, T, 67): offline smoothing
  (median, Gaussian; ``online = False``) or a causal recursion (kin-only KF, via ``step_observation``);
* **fusion** of simulation and observation inside the physics loop (``fuses = True``):
  ``gain(features, embedding, state) -> (K (B, 67, 67), state)`` for the Kalman update
  ``q_{t+1|t+1} = q_{t+1|t} + K (C q_hat - H q_{t+1|t})`` (paper eq. 3).

Filters with ``fuses = False`` and a simulator give the "PD tracks the (pre-filtered) observation" rows.
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench.core import state


class Filter(nn.Module):
    name = "filter"
    online = True       # causal: output at t depends on observations <= t only
    fuses = False       # provides a Kalman gain inside the physics loop
    learned = False     # has trainable parameters

    def preprocess(self, obs: torch.Tensor) -> torch.Tensor:
        """(B, T, 67) observation -> (B, T, 67) pre-filtered observation (default: unchanged).

        Online filters implement it as a loop over :meth:`step_observation`, so offline and online
        evaluation agree exactly.
        """
        s = self.init_observation_state(obs[:, 0])
        out = [obs[:, 0]]
        for t in range(1, obs.shape[1]):
            y, s = self.step_observation(obs[:, t], s, t)
            out.append(y)
        return torch.stack(out, 1)

    def init_observation_state(self, obs0: torch.Tensor):
        return None

    def step_observation(self, obs_t: torch.Tensor, s, t: int):
        """One causal pre-filter step: (B, 67) observation at frame t -> (B, 67) output, new state."""
        return obs_t, s

    # ---- fusion ---------------------------------------------------------------------------
    def init_gain_state(self, batch: int, device, dtype):
        return None

    def gain(self, features: torch.Tensor, embedding: torch.Tensor | None, s, t: int,
             mass_matrix: torch.Tensor | None = None):
        raise TypeError(f"filter {self.name!r} does not fuse simulation and observation")


def renormalize(q: torch.Tensor) -> torch.Tensor:
    """Filters work on the raw 67-vector; the root quaternion is re-normalised after any linear filter."""
    return state.normalize_root_quat(q)
