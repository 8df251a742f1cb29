"""Build the model and trainer from a composed config; run training."""
from __future__ import annotations

import json
import logging
from pathlib import Path

import lightning as L
from lightning.pytorch.callbacks import LearningRateMonitor, ProgressBar
from hydra.core.hydra_config import HydraConfig
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

from mtp.config import build_datamodule, ensure_dataset
from mtp.store import atomic_write_json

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


def run_config(cfg: DictConfig) -> dict:
    """The resolved config as saved in checkpoints (without Hydra's own node)."""
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.pop("hydra", None)  # present when composed with return_hydra_config; not resolvable here
    return OmegaConf.to_container(cfg, resolve=True)


def output_dir() -> Path:
    return Path(HydraConfig.get().runtime.output_dir)


def build_model(cfg: DictConfig, config: dict | None = None):
    kwargs = OmegaConf.to_container(cfg.model, resolve=True)
    model_cls = get_class(kwargs.pop("_target_"))
    return model_cls(**kwargs, loss=instantiate(cfg.loss), run_config=config)


def build_trainer(cfg: DictConfig, **overrides) -> L.Trainer:
    loggers = [instantiate(c) for c in (cfg.get("logger") or {}).values()]
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values()]
    # Lightning refuses a bar callback without a bar, and an LR monitor without a logger.
    if not cfg.trainer.get("enable_progress_bar", True):
        callbacks = [c for c in callbacks if not isinstance(c, ProgressBar)]
    if not loggers:
        callbacks = [c for c in callbacks if not isinstance(c, LearningRateMonitor)]
    return instantiate(cfg.trainer, logger=loggers or False, callbacks=callbacks, **overrides)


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


def is_baseline(cfg: DictConfig) -> bool:
    return str(cfg.model.get("_target_", "")).startswith("mtp.baselines")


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
    ``train_metrics.json`` into the run directory. A run directory that already holds this
    finished run is skipped; one that holds an interrupted run resumes from its ``last.ckpt``. A
    baseline (``model=ukf|cv``) has nothing to fit and is evaluated on the test split."""
    check_config(cfg)
    run_dir = output_dir()
    done = finished_run(run_dir, cfg)
    if done is not None:
        log.info("%s already holds this finished run; skipping it", run_dir)
        return done
    L.seed_everything(cfg.seed, workers=True)
    shard_dir = ensure_dataset(cfg)
    summary = run_dir / "train_metrics.json"
    if is_baseline(cfg):
        result = {"metrics": {}, "global_step": 0, "best_checkpoint": None, "last_checkpoint": None,
                  "shard_dir": str(shard_dir), "seed": cfg.seed,
                  "test": _evaluate(cfg, {"model": OmegaConf.to_container(cfg.model, resolve=True)})}
    else:
        result = _fit(cfg, shard_dir, summary)
        if cfg.get("test_after_fit"):
            result["test"] = test_checkpoint(cfg, result["best_checkpoint"] or result["last_checkpoint"])
    result.update(config=run_config(cfg), complete=True)
    atomic_write_json(summary, result)
    return result


def _fit(cfg: DictConfig, shard_dir: Path, summary: Path) -> dict:
    datamodule = build_datamodule(cfg, shard_dir)
    model = build_model(cfg, run_config(cfg))
    ckpt_path = cfg.get("ckpt_path")
    interrupted = summary.parent / "checkpoints" / "last.ckpt"
    if ckpt_path is None and interrupted.is_file():
        log.info("resuming the interrupted run in %s from %s", summary.parent, interrupted)
        ckpt_path = str(interrupted)
    summary.unlink(missing_ok=True)  # a resumed run in the same directory must not read the old one
    trainer = build_trainer(cfg)
    trainer.callbacks.append(RunSummary(summary, shard_dir=str(shard_dir), seed=cfg.seed))
    trainer.fit(model, datamodule, ckpt_path=ckpt_path)
    result = json.loads(summary.read_text())
    log.info("training done: %s", json.dumps(result["metrics"]))
    return result


def _evaluate(cfg: DictConfig, settings: dict) -> dict:
    """Evaluate on the test split exactly as ``eval.py`` would (``conf/eval.yaml``'s settings,
    updated by ``settings``); metrics.json, tables.md and calibration.png land in this run's
    directory."""
    from mtp.cli import REPO_ROOT
    from mtp.evaluation import evaluate

    eval_cfg = OmegaConf.load(REPO_ROOT / "conf" / "eval.yaml")
    del eval_cfg["defaults"]
    eval_cfg.merge_with({
        "paths": OmegaConf.to_container(cfg.paths, resolve=True), "data": None, "model": None, "split": "test",
        "accelerator": "cpu" if cfg.trainer.accelerator == "cpu" else "auto",
        "batch_size": max(int(cfg.data.loader.batch_size), 64), "num_workers": int(cfg.data.loader.num_workers),
        "workers": cfg.workers, "progress": bool(cfg.trainer.get("enable_progress_bar", True)),
        "horizon": cfg.horizon, "seed": cfg.seed})
    if settings.get("model") is not None:  # a baseline: this run's data and raster
        eval_cfg.merge_with({"data": OmegaConf.to_container(cfg.data, resolve=True),
                             "raster": OmegaConf.to_container(cfg.raster, resolve=True)})
    eval_cfg.merge_with(settings)
    return evaluate(eval_cfg)["metrics"]


def test_checkpoint(cfg: DictConfig, ckpt_path: str) -> dict:
    """Evaluate ``ckpt_path`` on the test split as ``eval.py`` would."""
    return _evaluate(cfg, {"ckpt_path": ckpt_path, "min_prob": cfg.model.min_prob})
