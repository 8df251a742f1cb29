"""LightningModule: backbone -> pooled features ⊕ normalised state -> M-mode head -> loss."""
from __future__ import annotations

import lightning as L
import torch
from torch import nn

from mtp.metrics import TrajectoryMetrics
from mtp.models.backbones import create_backbone
from mtp.models.head import MultiModalHead


class TrajectoryPredictor(L.LightningModule):
    """Multimodal trajectory predictor.

    ``forward(raster (B, C, S, S) uint8 or float in [0, 1], state (B, 3))`` returns the head's dict:
    ``traj`` (B, M, H, 2) in the actor frame at t (metres), ``logits`` (B, M), and ``cov``
    (B, M, H, 3) for MDN. The state (speed, acceleration, heading-change rate) is divided by
    ``state_scale`` before it enters the head.

    ``run_config`` is the resolved run config; it is saved in every checkpoint so ``eval.py`` can
    rebuild the exact model and raster setup.
    """

    def __init__(self, backbone: str, in_chans: int, raster_size: int, modes: int, horizon: int, loss: nn.Module,
                 pretrained: bool = False, head_hidden=(512,), dropout: float = 0.0,
                 state_scale=(10.0, 2.0, 0.5), lr: float = 1e-4, lr_decay: float = 0.9,
                 lr_decay_steps: int = 20000, min_prob: float = 0.2, channels_last: bool = False,
                 fan_deg: float = 30.0, fan_speed: float = 5.0,
                 run_config: dict | None = None):
        super().__init__()
        self.save_hyperparameters(ignore=["loss", "run_config"])
        self.backbone = create_backbone(backbone, in_chans=in_chans, pretrained=pretrained)
        min_size = getattr(self.backbone, "min_input_size", 1)
        if raster_size < min_size:
            raise ValueError(f"raster.size {raster_size} is too small for backbone '{backbone}' "
                             f"(needs at least {min_size} px)")
        self.loss = loss
        self.head = MultiModalHead(self.backbone.num_features, len(state_scale), modes, horizon, tuple(head_hidden),
                                   dropout, covariance=getattr(loss, "needs_covariance", False),
                                   fan_deg=fan_deg, fan_speed=fan_speed)
        self.register_buffer("state_scale", torch.tensor(state_scale, dtype=torch.float32), persistent=False)
        self.run_config = run_config
        self.val_metrics = TrajectoryMetrics(horizon, min_prob, modes=modes)
        if channels_last:
            self.to(memory_format=torch.channels_last)

    def forward(self, raster: torch.Tensor, state: torch.Tensor) -> dict[str, torch.Tensor]:
        if raster.dtype == torch.uint8:  # rasters travel as uint8 (4x less data); scaled on the device
            raster = raster.float().div_(255.0)
        if self.hparams.channels_last:
            raster = raster.contiguous(memory_format=torch.channels_last)
        features = self.backbone(raster)
        # The head regresses metres out to ~100 m: keep it in fp32 even under bf16 autocast
        # (bf16 keeps 8 significant bits: a 60 m end point would land on a 0.25 m grid).
        with torch.autocast(raster.device.type, enabled=False):
            return self.head(features.float(), state.float() / self.state_scale)

    def _step(self, batch):
        pred = self(batch["raster"], batch["state"])
        out = self.loss(pred, batch["future"], batch["future_valid"])
        return pred, out

    def training_step(self, batch, batch_idx):
        _, out = self._step(batch)
        self.log("train/loss", out["loss"], prog_bar=True, batch_size=len(batch["state"]))
        return out["loss"]

    def validation_step(self, batch, batch_idx):
        pred, out = self._step(batch)
        self.log("val/loss", out["loss"], prog_bar=True, batch_size=len(batch["state"]), sync_dist=True)
        self.val_metrics.update(pred["traj"], pred["logits"], batch["future"], batch["future_valid"],
                                batch["maneuver"])

    def on_validation_epoch_end(self):
        # Full metrics and tables come from mtp.evaluation; validation logs the headline numbers.
        for k, v in TrajectoryMetrics.summary(self.val_metrics.compute()).items():
            self.log(f"val/{k}", v, prog_bar=k == "ade")
        self.val_metrics.reset()

    def configure_optimizers(self):
        hp = self.hparams
        opt = torch.optim.Adam(self.parameters(), lr=hp.lr)
        # The paper: x0.9 every 20k iterations. StepLR counts optimizer steps here.
        sched = torch.optim.lr_scheduler.StepLR(opt, step_size=hp.lr_decay_steps, gamma=hp.lr_decay)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["mtp_config"] = self.run_config
