"""Evaluate a checkpoint: rebuild the exact model and raster setup from its saved config."""
from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from mtp.config import build_datamodule, dataset_spec, ensure_dataset
from mtp.store import atomic_write_json, read_manifest
from mtp.training import build_model, output_dir

log = logging.getLogger(__name__)


class CheckpointMismatch(ValueError):
    pass


def load_checkpoint(path) -> tuple[dict, DictConfig]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ckpt_path: no checkpoint at '{path}'")
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(ckpt, dict) or not ckpt.get("mtp_config"):
        raise ValueError(f"ckpt_path: '{path}' is not an mtp checkpoint (no saved run config)")
    return ckpt, OmegaConf.create(ckpt["mtp_config"])


def eval_config(cfg: DictConfig, saved: DictConfig) -> DictConfig:
    """The checkpoint's config, with this machine's paths and, if given, another data config."""
    run = saved.copy()
    run.paths = cfg.paths
    if cfg.get("data") is not None:
        run.data = OmegaConf.to_container(cfg.data, resolve=False)  # interpolates the checkpoint's horizon
    run.data.loader.batch_size = cfg.batch_size
    run.data.loader.num_workers = cfg.num_workers
    run.workers, run.overwrite = cfg.workers, cfg.overwrite
    if cfg.get("shard_dir"):
        run.data.store.dir = cfg.shard_dir
    return run


def check_shards(shard_dir: Path, run: DictConfig) -> dict:
    manifest = read_manifest(shard_dir)
    if manifest is None:
        raise FileNotFoundError(f"{shard_dir}: no manifest.json (not a precomputed dataset)")
    want = dataset_spec(run).to_dict()
    for key in ("raster", "samples"):
        have = manifest["config"][key]
        if key == "samples":  # the horizon is what the model depends on
            have, want_key = have["horizon"], want[key]["horizon"]
        else:
            want_key = want[key]
        if have != want_key:
            raise CheckpointMismatch(f"{shard_dir}: the shards' {key} config {have} does not match the checkpoint's "
                                     f"{want_key}; precompute with the checkpoint's raster config (leave shard_dir unset)")
    return manifest


def evaluate(cfg: DictConfig) -> dict:
    if cfg.split not in ("train", "val", "test"):
        raise ValueError(f"split must be train, val or test, got '{cfg.split}'")
    ckpt, saved = load_checkpoint(cfg.ckpt_path)
    run = eval_config(cfg, saved)
    shard_dir = Path(run.data.store.dir) if cfg.get("shard_dir") else ensure_dataset(run)
    manifest = check_shards(shard_dir, run)
    model = build_model(run, OmegaConf.to_container(saved))
    model.load_state_dict(ckpt["state_dict"])
    datamodule = build_datamodule(run, shard_dir)
    datamodule.setup()
    n = len(datamodule.datasets[cfg.split])
    if n == 0:
        raise ValueError(f"{shard_dir}: the {cfg.split} split has no samples")
    trainer = L.Trainer(accelerator=cfg.accelerator, devices=1, logger=False, enable_checkpointing=False,
                        use_distributed_sampler=False, enable_model_summary=False)
    loader = datamodule.loader(cfg.split, training=False)
    results = trainer.test(model, dataloaders=loader, verbose=False)[0]
    out = {"metrics": {k.removeprefix("test/"): float(v) for k, v in results.items()}, "split": cfg.split,
           "samples": n, "checkpoint": str(Path(cfg.ckpt_path).resolve()), "shard_dir": str(shard_dir),
           "dataset": {"name": run.data.name, "config_hash": manifest["config_hash"]},
           "config": OmegaConf.to_container(run, resolve=True)}
    atomic_write_json(output_dir() / "metrics.json", out)
    log.info("%s: %s", cfg.split, out["metrics"])
    return out
