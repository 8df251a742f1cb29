"""Training callbacks of our own (Lightning's are configured in ``conf/callbacks/`` directly)."""
from __future__ import annotations

import io
from pathlib import Path
from time import monotonic

import lightning as L
import torch

from mtp.data.raster import RenderContext
from mtp.evaluation.pictures import prediction_grid, write_png
from mtp.models.module import model_args


class ValidationPictures(L.Callback):
    """Every ``every_n_val``-th validation run, the first ``num_images`` samples of the validation set
    drawn with the model's modes (coloured by probability) and the ground truth (green) on their
    rasters (:func:`mtp.evaluation.pictures.prediction_grid`), logged as the image ``val/predictions``
    to a TensorBoard logger and, for the other loggers (CSV), written to
    ``<dirpath>/step<global step>.png``. Rank zero only; nothing when there is no logger.

    Args:
        every_n_val: validation runs between pictures (the sanity check does not count).
        num_images: samples in the grid (at most one validation batch).
        raster: the run's ``raster`` config (size, resolution, actor_position), to place the modes.
        dirpath: folder of the PNG files.
    """

    def __init__(self, every_n_val: int = 5, num_images: int = 8, raster: dict | None = None,
                 dirpath: str | None = None, cols: int = 4):
        if every_n_val < 1 or num_images < 1:
            raise ValueError(f"callbacks.val_pictures: every_n_val and num_images must be >= 1, got {every_n_val}, "
                             f"{num_images}")
        raster = dict(raster or {})
        self.ctx = RenderContext(int(raster.get("size", 300)), float(raster.get("resolution", 0.2)),
                                 tuple(raster.get("actor_position", (0.5, 0.75))))
        self.every_n_val, self.num_images, self.cols = int(every_n_val), int(num_images), int(cols)
        self.dirpath = Path(dirpath) if dirpath else None
        self.runs = 0
        self.written: list[Path] = []

    def on_validation_epoch_start(self, trainer, pl_module):
        if not trainer.sanity_checking:
            self.runs += 1

    def _due(self, trainer) -> bool:
        return (not trainer.sanity_checking and trainer.is_global_zero and bool(trainer.loggers)
                and self.runs % self.every_n_val == 0)

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        if batch_idx != 0 or dataloader_idx != 0 or not self._due(trainer):
            return
        n = min(self.num_images, len(batch["state"]))
        with torch.no_grad():
            pred = pl_module(*model_args(pl_module, batch, n))
        img = prediction_grid(batch["raster"][:n].cpu().numpy(), self.ctx, pred["traj"].float().cpu().numpy(),
                              pred["logits"].float().softmax(-1).cpu().numpy(),
                              batch["future"][:n].float().cpu().numpy(),
                              batch["future_valid"][:n].cpu().numpy(), cols=self.cols)
        step = int(trainer.global_step)
        to_png = False
        for logger in trainer.loggers:
            experiment = getattr(logger, "experiment", None)
            if hasattr(experiment, "add_image"):          # TensorBoard (torch.utils.tensorboard or tensorboardX)
                experiment.add_image("val/predictions", img, step, dataformats="HWC")
            else:
                to_png = True
        if to_png and self.dirpath is not None:
            path = self.dirpath / f"step{step:07d}.png"
            path.parent.mkdir(parents=True, exist_ok=True)
            write_png(path, img)
            self.written.append(path)


class SampleLog(L.Callback):
    """Which samples each rank trained and validated on: ``<dirpath>/rank<global rank>.pt`` holds
    ``{"train": {epoch: [batch indices, ...]}, "val": {epoch: [...]}}`` (``index`` of each batch, as
    lists of ints), written at the end of every training epoch and of fit. For checking a data order
    or a DDP partition (``+callbacks.samples._target_=mtp.run.callbacks.SampleLog
    +callbacks.samples.dirpath='${paths.run_dir}/samples'``); the sanity check is left out. Without
    ``dirpath``: ``<trainer.default_root_dir>/samples``."""

    def __init__(self, dirpath: str | None = None):
        self.dirpath = Path(dirpath) if dirpath else None
        self.seen: dict[str, dict[int, list[list[int]]]] = {"train": {}, "val": {}}

    def _add(self, kind: str, trainer, batch) -> None:
        self.seen[kind].setdefault(int(trainer.current_epoch), []).append(batch["index"].tolist())

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx):
        self._add("train", trainer, batch)

    def on_validation_batch_end(self, trainer, pl_module, outputs, batch, batch_idx, dataloader_idx=0):
        if not trainer.sanity_checking:
            self._add("val", trainer, batch)

    def _write(self, trainer) -> None:
        from mtp.data.store import atomic_write_bytes

        folder = self.dirpath or Path(trainer.default_root_dir) / "samples"
        folder.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        torch.save(self.seen, buf)
        atomic_write_bytes(folder / f"rank{trainer.global_rank}.pt", [buf.getvalue()])

    def on_train_epoch_end(self, trainer, pl_module):
        self._write(trainer)

    def on_fit_end(self, trainer, pl_module):
        self._write(trainer)


class ModelCheckpoint(L.pytorch.callbacks.ModelCheckpoint):
    """Lightning's ``ModelCheckpoint`` with ``last.ckpt`` the run's latest state at every save point.

    Lightning 2.6 writes ``last.ckpt`` only when it saves a top-k checkpoint in the same step, so with
    ``monitor: val/ade`` it held the best epoch so far, not the last one, and a run resumed from it
    went back to that epoch (measured: 10 epochs, the best at epoch 8, ``last.ckpt`` byte-identical
    to it). Here ``last.ckpt`` is also written after every validation (or training-epoch end, where
    the checkpointing runs there) at which the parent did not write it.

    A run folder that was moved or copied (``cp -r outputs/a outputs/b``, a folder brought from another
    machine) and is resumed from its own ``last.ckpt`` (``own_folder``, set by :mod:`mtp.run.train`)
    reads the saved checkpoint paths as this folder's files of the same names: Lightning, seeing
    another ``dirpath`` in the checkpoint, would forget them, write ``last-v1.ckpt`` beside the stale
    ``last.ckpt`` (so the next resume went back to the old state) and choose the best checkpoint
    among the new epochs only.

    ``last_every_minutes``: also write ``last.ckpt`` in the middle of an epoch once that many minutes of
    wall time have passed since the last one (checked every ``CHECK_EVERY`` steps, rank 0's clock
    broadcast so that every DDP rank saves together; the loader resumes mid-epoch exactly), so a run
    killed in an hour-long epoch loses minutes, not the epoch; None: at validations and epoch ends only.
    """

    #: True when the run resumes from its own folder's ``last.ckpt`` (wherever the folder was then)
    own_folder: bool = False
    #: steps between looks at the clock for ``last_every_minutes``
    CHECK_EVERY = 10

    def __init__(self, *args, last_every_minutes: float | None = None, **kwargs):
        if last_every_minutes is not None and (isinstance(last_every_minutes, bool)
                                               or not isinstance(last_every_minutes, (int, float))
                                               or not last_every_minutes > 0):
            raise ValueError(f"callbacks.checkpoint.last_every_minutes must be a positive number of minutes or null, "
                             f"got {last_every_minutes!r}")
        super().__init__(*args, **kwargs)
        self.last_every_minutes = last_every_minutes
        self._last_written = monotonic()

    def on_train_start(self, trainer, pl_module) -> None:
        super().on_train_start(trainer, pl_module)
        self._last_written = monotonic()

    def on_train_batch_end(self, trainer, pl_module, outputs, batch, batch_idx) -> None:
        super().on_train_batch_end(trainer, pl_module, outputs, batch, batch_idx)
        if self.last_every_minutes is None or not self.save_last or trainer.global_step % self.CHECK_EVERY:
            return
        due = monotonic() - self._last_written >= 60 * self.last_every_minutes
        if trainer.strategy.broadcast(due):
            self._write_last(trainer)

    def load_state_dict(self, state_dict: dict) -> None:
        saved = state_dict.get("dirpath")
        if self.own_folder and self.dirpath and saved and saved != self.dirpath:
            state_dict = self._in_this_folder(state_dict)
        super().load_state_dict(state_dict)

    def _in_this_folder(self, state: dict) -> dict:
        """``state`` with its checkpoint paths replaced by this ``dirpath``'s files of the same names
        (those that are not here dropped)."""
        def here(path):
            mine = Path(self.dirpath) / Path(path).name if path else None
            return str(mine) if mine is not None and mine.is_file() else ""

        best_k = {here(p): score for p, score in (state.get("best_k_models") or {}).items() if here(p)}
        return {**state, "dirpath": self.dirpath, "best_model_path": here(state.get("best_model_path")),
                "kth_best_model_path": here(state.get("kth_best_model_path")), "best_k_models": best_k,
                "last_model_path": here(state.get("last_model_path"))}

    def _write_last(self, trainer) -> None:
        if self.save_last and not self._should_skip_saving_checkpoint(trainer):
            self._save_last_checkpoint(trainer, self._monitor_candidates(trainer))
            self._last_written = monotonic()

    def on_validation_end(self, trainer, pl_module) -> None:
        super().on_validation_end(trainer, pl_module)
        if not self._should_save_on_train_epoch_end(trainer):
            self._write_last(trainer)

    def on_train_epoch_end(self, trainer, pl_module) -> None:
        super().on_train_epoch_end(trainer, pl_module)
        if self._should_save_on_train_epoch_end(trainer):
            self._write_last(trainer)
