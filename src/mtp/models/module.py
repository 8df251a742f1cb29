"""LightningModule: backbone -> pooled features ⊕ normalised state -> M-mode head -> loss.

Built by ``instantiate(cfg.model)`` (``conf/model/default.yaml``): the backbone, the loss and the
validation metrics arrive built, the head, optimizer and scheduler as partials that the module
completes (the head with the backbone's pooled width and the outputs the loss declares).
"""
from __future__ import annotations

import functools
import math
from typing import Callable

import lightning as L
import torch
from lightning.pytorch.utilities import rank_zero_warn
from torch import nn
from torchmetrics import MetricCollection

from mtp import metrics as M
from mtp.data.augment import DROPPABLE, layer_dropout_batch, mirror_batch, rotate_batch
from mtp.geometry import constant_velocity
from mtp.metrics.sources import PerSourceMetrics, rows
from mtp.models.backbones import backbone_name, min_input_size, pooled_width
from mtp.models.head import MultiModalHead
from mtp.models.losses import Loss


def add_cv_prior(traj: torch.Tensor, state: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
    """``traj`` (B, M, H, 2) plus the constant-velocity rollout of each actor's speed ``state[:, 0]``
    (m/s) along +x of its frame at ``times`` (H,) seconds: the modes as offsets from it."""
    return traj + constant_velocity(state[:, 0], times)[:, None]


INPUTS = ("raster", "state", "history")
HISTORY_INPUTS = ("history", "history_valid")     # the batch fields the ``history`` input reads


def history_input(state: torch.Tensor, history: torch.Tensor, history_valid: torch.Tensor,
                  dt: float = 0.1) -> torch.Tensor:
    """(B, 3P) what the head sees of the past: each past position's departure from the constant-
    velocity line through the actor at t (speed ``state[:, 0]`` m/s along +x of its frame), metres,
    0 where ``history_valid`` is False, then the valid flags (0/1).

    ``history`` (B, P, 2) is in the actor frame at t, ``history[:, p]`` at ``t - (P - p) dt``
    (:mod:`mtp.data.samples`). A smooth track at constant speed gives zeros; braking, turning and
    track noise (the jumps of interpolated 2-Hz keyframes, a tracker's jitter) each leave their
    own pattern, which the speed, acceleration and heading rate alone cannot tell apart."""
    P = history.shape[1]
    back = torch.arange(P, 0, -1, device=history.device, dtype=torch.float32) * dt          # (P,) s before t
    speed = state[:, :1].float()
    cv = torch.stack([-speed * back, torch.zeros_like(speed * back)], dim=-1)                # (B, P, 2)
    valid = history_valid.to(torch.float32)
    dev = (history.float() - cv) * valid[..., None]
    return torch.cat([dev.flatten(1), valid], dim=1)


def cut_history(history_valid: torch.Tensor, share: float, generator: torch.Generator | None = None) -> torch.Tensor:
    """``history_valid`` (B, P) with, for a random ``share`` of the rows, all but the last k steps
    marked unobserved (k uniform in 0 … P − 1 per row): tracks that began k steps before t (k = 0:
    first seen at t, as real logs have them)."""
    B, P = history_valid.shape
    if share <= 0:
        return history_valid
    dev = history_valid.device
    cut = torch.rand(B, device=dev, generator=generator) < share
    keep = torch.randint(0, P, (B,), device=dev, generator=generator)                 # steps kept, 0 … P - 1
    older = torch.arange(P, device=dev)[None, :] < (P - keep)[:, None]               # (B, P) before them
    return history_valid & ~(cut[:, None] & older)


def cut_batch_history(batch: dict, share: float) -> dict:
    """``batch`` with its history cut (:func:`cut_history`); where nothing of the history is left the
    acceleration and heading rate are 0, as :func:`mtp.data.samples.actor_state` gives an actor first
    seen at t."""
    valid = cut_history(batch["history_valid"], share)
    state = torch.where(valid.any(1, keepdim=True) | (torch.arange(3, device=valid.device) == 0), batch["state"],
                        torch.zeros_like(batch["state"]))
    return {**batch, "history_valid": valid, "state": state}


def predict(backbone: nn.Module, head: nn.Module, raster: torch.Tensor, state: torch.Tensor,
            state_scale: torch.Tensor, inputs=("raster", "state"), prior_time: torch.Tensor | None = None,
            history: torch.Tensor | None = None, history_valid: torch.Tensor | None = None) -> dict:
    """Head outputs for a float raster (B, C, S, S) in [0, 1] and the raw state (B, 3): the inputs
    ``inputs`` names (the backbone is not run without ``raster``; ``history`` needs ``history``
    (B, P, 2) and ``history_valid`` (B, P), :func:`history_input`), the head in fp32 even under
    autocast, the constant-velocity prior added when ``prior_time`` (H,) is given. The one forward
    of :class:`TrajectoryPredictor` and :class:`ExportedPredictor`."""
    B = state.shape[0]
    features = backbone(raster) if "raster" in inputs else state.new_zeros(B, 0)
    # The head regresses metres out to ~100 m: keep it in fp32 even under bf16 autocast
    # (bf16 keeps 8 significant bits: a 60 m end point would land on a 0.25 m grid).
    with torch.autocast(raster.device.type, enabled=False):
        state_in = state.float() / state_scale if "state" in inputs else state.new_zeros(B, 0).float()
        if "history" in inputs:
            if history is None or history_valid is None:
                raise ValueError("model.inputs has history: the forward needs history (B, P, 2) and "
                                 "history_valid (B, P)")
            state_in = torch.cat([state_in, history_input(state, history, history_valid, getattr(head, "dt", 0.1))], 1)
        out = head(features.float(), state_in)
        if prior_time is not None:
            out = {**out, "traj": add_cv_prior(out["traj"], state, prior_time)}
        return out


# torch's schedulers over a whole run, and the argument that holds its length in optimizer steps
RUN_LENGTH = {torch.optim.lr_scheduler.CosineAnnealingLR: "T_max", torch.optim.lr_scheduler.OneCycleLR: "total_steps"}


def with_run_length(factory: Callable, steps: int | Callable[[], int]) -> Callable:
    """``factory`` (a scheduler partial) with the run's length, ``steps`` optimizer steps (or a function
    giving it, called only when needed), filled in where its scheduler spans a whole run
    (:data:`RUN_LENGTH`) and the config left the length out."""
    key = RUN_LENGTH.get(getattr(factory, "func", None))
    if key is None or key in getattr(factory, "keywords", {}):
        return factory
    steps = steps() if callable(steps) else steps
    if steps < 1:
        raise ValueError(f"model.scheduler: {factory.func.__name__} spans the run, but the run has {steps} "
                         f"optimizer steps (trainer.max_epochs / max_steps)")
    return functools.partial(factory, **{key: steps})


class TrajectoryPredictor(L.LightningModule):
    """Multimodal trajectory predictor.

    ``forward(raster (B, C, S, S) uint8 or float in [0, 1], state (B, 3))`` returns the head's dict:
    ``traj`` (B, M, H, 2) in the actor frame at t (metres), ``logits`` (B, M), and ``cov``
    (B, M, H, 3) when the loss asks for it (MDN). The state (speed m/s, acceleration m/s²,
    heading-change rate rad/s) is divided by ``state_scale`` before it enters the head (default 1:
    its own units, as in the paper; the former (10, 2, 0.5) left the state nearly unused by a head
    that also sees the raster features, docs/RESULTS.md); an infinite scale (``.inf`` in YAML,
    ``inf`` on the command line) leaves that quantity out: it enters the head as exactly 0
    (docs/RESULTS.md measures ``experiment=real_transfer`` without the acceleration that way; the CV prior
    still uses the raw speed).

    Args:
        backbone: a module with the timm contract (:mod:`mtp.models.backbones`).
        head: ``MultiModalHead`` partial taking ``in_features``, ``state_dim`` and ``covariance``.
        loss: a :class:`mtp.models.losses.Loss`.
        optimizer: partial taking the parameters; scheduler: partial taking the optimizer (or None),
            stepped every optimizer step.
        metrics: the validation metrics (``conf/metrics``), logged as ``val/<key>``.
        raster_size: S, checked against the backbone's smallest input.
        channels_last: memory layout of the backbone (faster with bf16 on CPUs and tensor cores).
        compile: ``torch.compile`` the backbone for training (in place; checkpoints unchanged).
        kinematic_prior: ``none`` (the paper: the head's outputs are the trajectories) or ``cv``: the
            head predicts every mode as an offset from the constant-velocity rollout of the actor's
            speed along its heading (+x of the actor frame, 10 Hz steps), which is added to it.
        inputs: what the head sees, ``raster``, ``state`` and/or ``history`` (the paper: the first
            two). Without ``raster`` the backbone is not run (a state-only model); without ``state``
            the head gets the pooled raster features alone; ``history`` adds the past positions'
            departure from the constant-velocity line (:func:`history_input`, ``3 * history_steps``
            numbers), so the forward then also takes the batch's ``history`` and ``history_valid``
            (``extra_inputs``). For ablations (docs/TRAINING.md) and real transfer (docs/RESULTS.md).
        history_steps: P, the samples' ``data.samples.history_steps`` (read only with ``history``).
        history_dropout: with ``history``, the share of training samples whose history is cut to its
            last k steps (k uniform in 0 … P − 1; the older ones marked unobserved, and with none left
            the acceleration and heading rate 0: :func:`cut_batch_history`), so the head meets tracks
            that began less than P steps before t, as real logs have them (6 % of the nuScenes
            samples, half of those first seen at t) and the built-in world never does.
        freeze_backbone_steps: fine-tuning (``init_from``): the backbone's weights and its
            batch-norm statistics stay fixed for the first N optimizer steps, only the head learns.
        rotate_deg: every training sample's world rotated about its actor by an angle uniform in
            ±rotate_deg degrees (raster, futures and history with it: :func:`mtp.data.augment.rotate_batch`),
            as a heading estimate that far off the direction of motion gives; 0 (the paper) rotates nothing.
        layer_dropout: {layer: share}: that share of the training samples drawn without the layer (one of
            :data:`mtp.data.augment.DROPPABLE`, found in the drawn raster by its colours:
            :func:`mtp.data.augment.layer_dropout_batch`), so the model cannot lean on one layer alone; {} or
            every share 0 (the paper) drops nothing.
        actor_column, actor_row: the actor's place in the raster (shares of its width and height:
            ``raster.actor_position``), the mirror's axis and the rotation's centre.
        mode_temperature: T > 0; out of training (evaluation, prediction, export) the mode logits are
            divided by it, so the probabilities are softmax(logits / T): T > 1 flattens over-confident
            modes. 1 (the default, the paper) changes nothing; a value fitted where the model is to be used
            is what ``mode_calibration``'s temperature grid reports (:class:`mtp.metrics.ModeCalibration`).
        run_config: the resolved run config, saved in every checkpoint so ``eval.py`` can rebuild
            the exact model and raster setup.
    """

    def __init__(self, backbone: nn.Module, head: Callable[..., MultiModalHead], loss: Loss,
                 optimizer: Callable, scheduler: Callable | None = None, metrics: MetricCollection | None = None,
                 raster_size: int = 300, state_scale=(1.0, 1.0, 1.0), channels_last: bool = False,
                 compile: bool = False, kinematic_prior: str = "none", inputs=("raster", "state"),
                 freeze_backbone_steps: int = 0, history_steps: int = 10, history_dropout: float = 0.0,
                 mirror: float = 0.0, actor_column: float = 0.5, mode_temperature: float = 1.0,
                 rotate_deg: float = 0.0, actor_row: float = 0.75, layer_dropout: dict | None = None,
                 run_config: dict | None = None):
        super().__init__()
        self.save_hyperparameters(ignore=["backbone", "head", "loss", "optimizer", "scheduler", "metrics",
                                          "run_config"])
        self.backbone = backbone
        need = min_input_size(backbone)
        if raster_size < need:
            raise ValueError(f"raster.size {raster_size} is too small for backbone '{backbone_name(backbone)}' "
                             f"(needs at least {need} px)")
        if not isinstance(loss, Loss):
            raise ValueError(f"loss: {type(loss).__name__} is not an mtp.models.losses.Loss")
        self.loss = loss
        self.inputs = tuple(inputs)
        if not self.inputs or set(self.inputs) - set(INPUTS) or not {"raster", "state"} & set(self.inputs):
            raise ValueError(f"model.inputs must name raster and/or state (and optionally history), got {list(inputs)}")
        if "history" in self.inputs and int(history_steps) < 1:
            raise ValueError(f"model.history_steps must be >= 1 with model.inputs history, got {history_steps}")
        self.extra_inputs = HISTORY_INPUTS if "history" in self.inputs else ()
        if not 0.0 <= float(history_dropout) <= 1.0:
            raise ValueError(f"model.history_dropout must be in [0, 1], got {history_dropout}")
        self.history_dropout = float(history_dropout)
        if not 0.0 <= float(mirror) <= 1.0:
            raise ValueError(f"model.mirror must be in [0, 1] (the share of training samples mirrored), got {mirror}")
        self.mirror = float(mirror)
        self.mirror_column = int(round(float(actor_column) * raster_size))     # the actor's pixel column u0
        if not 0.0 <= float(rotate_deg) <= 45.0:
            raise ValueError(f"model.rotate_deg must be in [0, 45] (degrees either way), got {rotate_deg}")
        self.rotate = math.radians(float(rotate_deg))
        self.actor_row = int(round(float(actor_row) * raster_size))            # the actor's pixel row v0
        shares = {str(k): float(v) for k, v in dict(layer_dropout or {}).items()}
        bad = {k: v for k, v in shares.items() if k not in DROPPABLE or not 0.0 <= v <= 1.0}
        if bad:
            raise ValueError(f"model.layer_dropout: expected layer: share with a layer of {', '.join(DROPPABLE)} and a "
                             f"share in [0, 1], got {bad}")
        self.layer_dropout = {k: v for k, v in shares.items() if v > 0}
        if not float(mode_temperature) > 0:
            raise ValueError(f"model.mode_temperature must be > 0 (the mode logits are divided by it), "
                             f"got {mode_temperature}")
        self.mode_temperature = float(mode_temperature)
        self.head = head(in_features=pooled_width(backbone) if "raster" in self.inputs else 0,
                         state_dim=(len(state_scale) if "state" in self.inputs else 0)
                         + (3 * int(history_steps) if "history" in self.inputs else 0),
                         covariance="cov" in loss.outputs)
        if len(state_scale) != 3 or not all(float(x) > 0 for x in state_scale):
            raise ValueError(f"model.state_scale must be 3 positive divisors (speed, acceleration, heading rate; inf "
                             f"leaves one out), got {list(state_scale)}")
        self.register_buffer("state_scale", torch.tensor(state_scale, dtype=torch.float32), persistent=False)
        self.optimizer_factory, self.scheduler_factory = optimizer, scheduler
        self.run_config = run_config
        self.val_metrics = metrics
        self.channels_last = False
        if channels_last:
            self.set_channels_last(True)
        self.compile_backbone = compile
        if kinematic_prior not in ("none", "cv"):
            raise ValueError(f"model.kinematic_prior must be none or cv, got '{kinematic_prior}'")
        self.kinematic_prior = kinematic_prior
        steps = torch.arange(1, self.head.horizon + 1, dtype=torch.float32) * getattr(self.head, "dt", 0.1)
        self.register_buffer("prior_time", steps, persistent=False)   # (H,) seconds after t
        if int(freeze_backbone_steps) < 0:
            raise ValueError(f"model.freeze_backbone_steps must be >= 0, got {freeze_backbone_steps}")
        self.freeze_backbone_steps = int(freeze_backbone_steps)

    def setup(self, stage: str) -> None:
        # A mix of sources (its data module says which, validation_sources): validation also per source
        # (val/<source>/<key>), the pooled val/<key> over the trained sources only (mtp.metrics.sources).
        dm = getattr(self.trainer, "datamodule", None) if self._trainer is not None else None
        if (hasattr(dm, "validation_sources") and len(dm.source_names) > 1 and self.val_metrics is not None
                and stage in ("fit", "validate")):
            self.source_metrics = PerSourceMetrics(self.val_metrics, *dm.validation_sources())
            self._unseen_sources: set[str] = set()
        # torch.compile for training only (model.compile=true): in place, so the checkpoint's keys stay
        # the plain module's and every checkpoint loads without it; the first steps pay for compiling.
        if stage == "fit" and self.compile_backbone and not getattr(self, "_compiled", False):
            self.backbone.compile()
            self._compiled = True

    @property
    def modes(self) -> int:
        return self.head.modes

    def set_channels_last(self, on: bool = True) -> None:
        """Memory layout of the backbone's inputs and weights (the same model; faster on CPU)."""
        self.channels_last = on
        self.to(memory_format=torch.channels_last if on else torch.contiguous_format)

    def forward(self, raster: torch.Tensor, state: torch.Tensor, history: torch.Tensor | None = None,
                history_valid: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        if raster.dtype == torch.uint8:  # rasters travel as uint8 (4x less data); scaled on the device
            raster = raster.float().div_(255.0)
        if self.channels_last:
            raster = raster.contiguous(memory_format=torch.channels_last)
        if self.extra_inputs and history is not None and history.shape[1] != int(self.hparams.history_steps):
            raise ValueError(f"history: {history.shape[1]} past steps, the model was trained on "
                             f"model.history_steps={self.hparams.history_steps} (data.samples.history_steps)")
        out = predict(self.backbone, self.head, raster, state, self.state_scale, self.inputs,
                      self.prior_time if self.kinematic_prior == "cv" else None, history, history_valid)
        if not self.training and self.mode_temperature != 1.0:     # calibrated mode probabilities (eval only)
            out = {**out, "logits": out["logits"] / self.mode_temperature}
        return out

    def _step(self, batch):
        pred = self(*model_args(self, batch))
        out = self.loss(pred, batch["future"], batch["future_valid"])
        return pred, out

    def on_train_batch_start(self, batch, batch_idx):
        # Lightning puts the module in train mode at every epoch (and after validation): the frozen
        # backbone is put back in eval mode here, so its batch-norm statistics stay fixed too.
        frozen = self.trainer.global_step < self.freeze_backbone_steps
        if frozen:
            self.backbone.eval()
        if getattr(self, "_backbone_frozen", False) != frozen:
            self.backbone.requires_grad_(not frozen)
            self._backbone_frozen = frozen

    def _step_draw(self, lever: int) -> torch.Generator:
        """The generator of augmentation ``lever``'s draw at this step: seeded by the run's seed and the step alone,
        so a resumed run draws alike whatever came before it."""
        return torch.Generator().manual_seed((torch.initial_seed() + 7919 * self.global_step + lever) % 2**63)

    def training_step(self, batch, batch_idx):
        if self.layer_dropout:
            batch = layer_dropout_batch(batch, self.layer_dropout, self._step_draw(2))
        if self.mirror > 0:
            batch = mirror_batch(batch, self.mirror, self.mirror_column, self._step_draw(0))
        if self.rotate > 0:
            batch = rotate_batch(batch, self.rotate, self.mirror_column, self.actor_row, self._step_draw(1))
        if self.extra_inputs and self.history_dropout > 0:
            batch = cut_batch_history(batch, self.history_dropout)
        _, out = self._step(batch)
        self.log("train/loss", out["loss"], prog_bar=True, batch_size=len(batch["state"]))
        return out["loss"]

    def validation_step(self, batch, batch_idx):
        pred = self(*model_args(self, batch))
        inputs, target = M.inputs(pred, batch), {"future": batch["future"], "mask": batch["future_valid"]}
        sources = getattr(self, "source_metrics", None)
        if sources is not None and "source" in batch:   # per source, then the pool of the trained ones
            keep = sources.update(batch["source"], inputs)
            pred, inputs, target = rows(pred, keep), rows(inputs, keep), rows(target, keep)
        n = len(target["future"])
        if n:
            out = self.loss(pred, target["future"], target["mask"])
            self.log("val/loss", out["loss"], prog_bar=True, batch_size=n, sync_dist=True)
            if self.val_metrics is not None:
                self.val_metrics.update(**inputs)

    def on_validation_epoch_end(self):
        # Every metric of the evaluation, headline numbers only; metrics.json and tables come from mtp.evaluation.
        if self.val_metrics is None:
            return
        for k, v in M.summary(self.val_metrics, M.compute(self.val_metrics)).items():
            self.log(f"val/{k}", v, prog_bar=k == "ade")
        self.val_metrics.reset()
        if getattr(self, "source_metrics", None) is None:
            return
        found, missing = self.source_metrics.compute()
        for name, values in found.items():
            for k, v in values.items():
                self.log(f"val/{name}/{k}", v)
        for name in sorted(set(missing) - self._unseen_sources):     # none of its batches in this validation
            self._unseen_sources.add(name)
            rank_zero_warn(f"val/{name}: no validation samples of data.sources.{name} this epoch "
                           f"(trainer.limit_val_batches={self.trainer.limit_val_batches}); val/{name}/* "
                           "are not logged")

    def configure_optimizers(self):
        opt = self.optimizer_factory(self.parameters())
        if self.scheduler_factory is None:
            return opt
        # The paper: x0.9 every 20k iterations; the scheduler counts optimizer steps. A schedule over the whole
        # run (cosine) left without its length gets the run's: max_epochs x steps an epoch, or max_steps.
        factory = with_run_length(self.scheduler_factory, lambda: int(self.trainer.estimated_stepping_batches))
        return {"optimizer": opt, "lr_scheduler": {"scheduler": factory(opt), "interval": "step"}}

    def on_train_start(self) -> None:
        scheduler = self.lr_schedulers()
        key = RUN_LENGTH.get(type(scheduler))
        if key is None:
            return
        length, run = getattr(scheduler, key), int(self.trainer.estimated_stepping_batches)
        if length != run:      # resumed with another max_epochs / max_steps: the checkpoint's schedule goes on
            rank_zero_warn(f"model.scheduler: the resumed {type(scheduler).__name__} spans {length} steps (its "
                           f"{key}, from the checkpoint), this run {run}; the learning rate follows the checkpoint's "
                           f"schedule (a new one over the added steps: init_from=<ckpt> instead of ckpt_path)")

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["mtp_config"] = self.run_config



def model_args(model: nn.Module, batch: dict, n: int | None = None) -> tuple:
    """The positional inputs ``model`` takes from ``batch`` (the first ``n`` rows of each): raster,
    state, then what its ``extra_inputs`` names (e.g. the history)."""
    keys = ("raster", "state", *getattr(model, "extra_inputs", ()))
    return tuple(batch[k] if n is None else batch[k][:n] for k in keys)


class ExportedPredictor(nn.Module):
    """What an exported model runs (``src/export.py``): ``forward(raster (B, C, S, S) uint8, state
    (B, 3) float32) -> (traj (B, M, H, 2) actor frame at t in metres, probs (B, M))``; a model whose
    inputs include ``history`` also takes ``history`` (B, P, 2) float32 (actor frame at t, metres) and
    ``history_valid`` (B, P) bool after the state (``extra_inputs``).

    The softmax is taken here, once; the trained module returns logits. A plain ``nn.Module`` of
    the predictor's backbone and head (a LightningModule cannot be traced outside a Trainer), fp32,
    no autocast, any batch size."""

    def __init__(self, model: TrajectoryPredictor):
        super().__init__()
        self.backbone, self.head = model.backbone, model.head
        self.register_buffer("state_scale", model.state_scale.clone())
        self.prior, self.inputs = model.kinematic_prior == "cv", model.inputs
        self.extra_inputs = tuple(model.extra_inputs)
        self.register_buffer("prior_time", model.prior_time.clone())
        self.mode_temperature = float(getattr(model, "mode_temperature", 1.0))

    def forward(self, raster: torch.Tensor, state: torch.Tensor, history: torch.Tensor | None = None,
                history_valid: torch.Tensor | None = None):
        out = predict(self.backbone, self.head, raster.float() / 255.0, state, self.state_scale, self.inputs,
                      self.prior_time if self.prior else None, history, history_valid)
        return out["traj"], (out["logits"] / self.mode_temperature).softmax(dim=-1)
