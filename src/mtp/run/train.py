"""Training orchestration: check the config, precompute if needed, fit, test the checkpoint."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import lightning as L
from omegaconf import DictConfig

from mtp.data.store import atomic_write_json
from mtp.run.builders import build_baseline, build_datamodule, build_model, build_trainer, ensure_dataset, run_config
from mtp.run.evaluate import evaluate_baseline, evaluate_checkpoint

log = logging.getLogger(__name__)


def check_config(cfg: DictConfig) -> None:
    """Impossible settings fail here with the field's name, before anything heavy starts."""
    if not isinstance(cfg.modes, int) or cfg.modes < 1:
        raise ValueError(f"modes must be an integer >= 1 (modes=1 is STP), got {cfg.modes}")
    if not isinstance(cfg.horizon, int) or cfg.horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {cfg.horizon}")
    if cfg.data.samples.horizon != cfg.horizon:
        raise ValueError(f"data.samples.horizon ({cfg.data.samples.horizon}) must equal horizon ({cfg.horizon})")
    for key in ("batch_size", "num_workers"):
        if cfg.data.loader[key] < (1 if key == "batch_size" else 0):
            raise ValueError(f"data.loader.{key} is {cfg.data.loader[key]}")
    if cfg.get("ckpt_path") and not Path(cfg.ckpt_path).is_file():
        raise FileNotFoundError(f"ckpt_path: no checkpoint at '{cfg.ckpt_path}'")
    if not cfg.get("label"):
        raise ValueError("label: every run needs a row label (set by loss/method configs, or label=<name>)")


class RunSummary(L.Callback):
    """Writes ``train_metrics.json`` from rank 0 at the end of fit. It runs inside the training
    process, so under ``ddp_spawn`` the step count and checkpoint paths are the workers' (the
    launching process never sees them)."""

    def __init__(self, path: Path, **extra):
        self.path, self.extra = path, extra

    def on_fit_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        ckpt = trainer.checkpoint_callback
        atomic_write_json(self.path, {
            "metrics": {k: float(v) for k, v in trainer.callback_metrics.items()},
            "global_step": trainer.global_step,
            "best_checkpoint": (ckpt.best_model_path or None) if ckpt else None,
            "last_checkpoint": (ckpt.last_model_path or None) if ckpt else None, **self.extra})


def finished_run(run_dir: Path, cfg: DictConfig) -> dict | None:
    """The summary of a run that already finished in ``run_dir`` with this same config (so a
    re-launched sweep skips it), else None."""
    path = run_dir / "train_metrics.json"
    if not path.is_file():
        return None
    done = json.loads(path.read_text())
    same = _comparable(done.get("config") or {}) == _comparable(run_config(cfg))
    return done if done.get("complete") and same else None


def _comparable(config: dict) -> dict:
    """A run config without what may differ between launches of the same run."""
    return {k: v for k, v in config.items() if k not in ("paths", "ckpt_path", "workers", "overwrite")}


def train(cfg: DictConfig) -> dict:
    """Precompute if needed, fit, evaluate on the test split if asked, and write
    ``train_metrics.json`` into the run directory ``paths.run_dir``. A run directory that already
    holds this finished run is skipped; one that holds an interrupted run resumes from its
    ``last.ckpt``. A baseline (``baseline=ukf|cv``, e.g. ``method=ukf``) has nothing to fit and is
    evaluated on the test split."""
    check_config(cfg)
    run_dir = Path(cfg.paths.run_dir)
    done = finished_run(run_dir, cfg)
    if done is not None:
        log.info("%s already holds this finished run; skipping it", run_dir)
        return done
    L.seed_everything(cfg.seed, workers=True)
    shards = ensure_dataset(cfg)
    summary = run_dir / "train_metrics.json"
    if cfg.get("baseline") is not None:
        test = evaluate_baseline(build_baseline(cfg.baseline), cfg, shards, run_dir)
        result = {"metrics": {}, "global_step": 0, "best_checkpoint": None, "last_checkpoint": None,
                  "shard_dir": str(shards), "seed": cfg.seed, "test": test["metrics"]}
    else:
        result = _fit(cfg, shards, summary)
        if cfg.get("test_after_fit"):
            ckpt = result["best_checkpoint"] or result["last_checkpoint"]
            result["test"] = evaluate_checkpoint(ckpt, cfg, run_dir)["metrics"]
    result.update(config=run_config(cfg), complete=True)
    atomic_write_json(summary, result)
    return result


def _fit(cfg: DictConfig, shards: Path, summary: Path) -> dict:
    datamodule = build_datamodule(cfg, shards)
    model = build_model(cfg, run_config(cfg))
    ckpt_path = cfg.get("ckpt_path")
    interrupted = summary.parent / "checkpoints" / "last.ckpt"
    if ckpt_path is None and interrupted.is_file():
        log.info("resuming the interrupted run in %s from %s", summary.parent, interrupted)
        ckpt_path = str(interrupted)
    summary.unlink(missing_ok=True)  # a resumed run in the same directory must not read the old one
    trainer = build_trainer(cfg)
    trainer.callbacks.append(RunSummary(summary, shard_dir=str(shards), seed=cfg.seed))
    trainer.fit(model, datamodule, ckpt_path=ckpt_path)
    result = json.loads(summary.read_text())
    log.info("training done: %s", json.dumps(result["metrics"]))
    return result
