"""The meta-PD gains (paper eq. 7): ``kp, kd = ceiling_group * sigmoid(x / T)`` from OSDNet's PD head.

Configured by ``dynamics.gains`` (``configs/dynamics/pd.yaml``): one ceiling per tangent group (root
translation, root rotation, joints) for kp and for kd, learnable or fixed, and the sigmoid's temperature.
"""

from __future__ import annotations

import torch
from torch import nn

from osdbench.core import state


class PDGains(nn.Module):
    """Raw PD-head outputs (B, 132) = [kp part, kd part] -> kp, kd (B, 66) each."""

    def __init__(self, kp_ceiling, kd_ceiling, temperature: float, learnable: bool):
        super().__init__()
        self.temperature = float(temperature)
        group = state.tangent_group_index()
        # each tangent entry's ceiling in cat([kp ceilings, kd ceilings]), for [kp (66), kd (66)] side by side
        self.register_buffer("_group2", torch.cat([group, group + len(kp_ceiling)]), persistent=False)
        self.log_kp_ceiling = nn.Parameter(torch.log(torch.tensor(list(kp_ceiling), dtype=torch.float32)),
                                           requires_grad=bool(learnable))
        self.log_kd_ceiling = nn.Parameter(torch.log(torch.tensor(list(kd_ceiling), dtype=torch.float32)),
                                           requires_grad=bool(learnable))

    def forward(self, raw: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        ceilings = torch.cat([self.log_kp_ceiling, self.log_kd_ceiling]).exp().index_select(-1, self._group2)
        gains = ceilings.to(raw) * torch.sigmoid(raw if self.temperature == 1.0 else raw / self.temperature)
        return gains[:, : state.QD_DIM], gains[:, state.QD_DIM:]
