"""The Lightning system: training of one ablation row with the paper's recipe."""

from __future__ import annotations

import lightning as L
import torch

from osdbench.core.losses import osdcap_loss
from osdbench.method.system import OSDSystem


class NonFiniteLossError(RuntimeError):
    """Raised when a loss term is NaN/inf; the runner saves a checkpoint and reports the term."""


class OSDModule(L.LightningModule):
    def __init__(self, cfg):
        super().__init__()
        self.cfg = cfg
        self.system = OSDSystem.from_config(cfg)

    def forward(self, obs):
        return self.system.rollout(obs)

    def _loss(self, batch):
        subject = batch.get("bone_log_scale")
        out = self.system.rollout(batch["observation"], batch.get("valid"), subject)

        def keypoints(q):  # (B, T, 67) -> (B, T, 26, 3) on each window's own skeleton (model.skeleton)
            return self.system.keypoints(q, subject)

        return osdcap_loss(out, batch, keypoints, self.cfg.trainer.loss, self.system.dt,
                           epoch=self.current_epoch, warmup_epochs=int(self.cfg.trainer.warmup_epochs))

    def training_step(self, batch, batch_idx):
        loss, terms = self._loss(batch)
        if not torch.isfinite(loss):
            bad = [k for k, v in terms.items() if not torch.isfinite(v)] or ["total"]
            raise NonFiniteLossError(
                f"non-finite loss at epoch {self.current_epoch}, step {self.global_step} (batch {batch_idx}): "
                f"term '{bad[0]}' = {terms.get(bad[0], loss).item()}")
        self.log("train/loss", loss, prog_bar=True, on_step=True, on_epoch=True, batch_size=batch["q"].shape[0])
        for k, v in terms.items():
            self.log(f"train/{k}", v, batch_size=batch["q"].shape[0])
        return loss

    def validation_step(self, batch, batch_idx):
        loss, _ = self._loss(batch)
        self.log("val/loss", loss, prog_bar=True, batch_size=batch["q"].shape[0])
        return loss

    def configure_optimizers(self):
        t = self.cfg.trainer
        opt_cls = {"adamax": torch.optim.Adamax, "adam": torch.optim.Adam, "adamw": torch.optim.AdamW}
        if t.optimizer not in opt_cls:
            raise ValueError(f"trainer.optimizer must be one of {sorted(opt_cls)}, got {t.optimizer!r}")
        opt = opt_cls[t.optimizer](self.parameters(), lr=float(t.lr))
        warm, milestones, gamma = int(t.warmup_epochs), [int(m) for m in t.milestones], float(t.gamma)

        def factor(epoch: int) -> float:
            f = (epoch + 1) / warm if epoch < warm else 1.0
            return f * gamma ** sum(epoch >= m for m in milestones)

        return {"optimizer": opt, "lr_scheduler": torch.optim.lr_scheduler.LambdaLR(opt, factor)}
