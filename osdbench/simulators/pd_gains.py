"""The meta-PD gains (paper eq. 7): ``kp, kd = ceiling_group * sigmoid(x / T)`` from OSDNet's PD head.

Configured by ``dynamics.gains`` (``configs/dynamics/pd.yaml``): the ceilings, given per tangent group (root
translation, root rotation, joints) for kp and for kd, learned per coordinate (``per_coordinate``: 66 each, the
authors' ``lim_p`` / ``lim_d``) or per group (3 each), learnable or fixed, and the sigmoid's temperature (the
authors' 0.5). The ceilings are learned as logs (they stay positive; the authors' are plain parameters).
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench.core import state


class PDGains(nn.Module):
    """Raw PD-head outputs (B, 132) = [kp part, kd part] -> kp, kd (B, 66) each."""

    def __init__(self, kp_ceiling, kd_ceiling, temperature: float, learnable: bool, per_coordinate: bool):
        super().__init__()
        self.temperature = float(temperature)
        group = state.tangent_group_index()
        n = state.QD_DIM if per_coordinate else len(kp_ceiling)
        # each tangent entry's ceiling in cat([kp ceilings, kd ceilings]), for [kp (66), kd (66)] side by side
        index = torch.arange(state.QD_DIM) if per_coordinate else group
        self.register_buffer("_group2", torch.cat([index, index + n]), persistent=False)

        def log_ceiling(values):
            logs = torch.log(torch.tensor(list(values), dtype=torch.float32))
            return nn.Parameter(logs[group].clone() if per_coordinate else logs, requires_grad=bool(learnable))
        self.log_kp_ceiling = log_ceiling(kp_ceiling)
        self.log_kd_ceiling = log_ceiling(kd_ceiling)

    def forward(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ceilings = torch.cat([self.log_kp_ceiling, self.log_kd_ceiling]).exp().index_select(-1, self._group2)
        gains = ceilings.to(raw) * torch.sigmoid(raw if self.temperature == 1.0 else raw / self.temperature)
        return gains[:, : state.QD_DIM], gains[:, state.QD_DIM:]
