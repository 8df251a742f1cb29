"""Evaluation orchestration: a checkpoint or a baseline, the data it is scored on, and the metrics.

- :func:`evaluate` runs ``eval.py``'s config (``ckpt_path=…`` or ``baseline=ukf|cv``).
- :func:`evaluate_checkpoint` scores a checkpoint (also test-after-fit of ``train.py``);
  :func:`evaluate_baseline` a baseline on a run's data. A lane-following checkpoint is scored on the
  plain shards every other row uses, with its candidate rasters rendered per sample.

All three end in :func:`mtp.evaluation.evaluate_model`, with the settings of ``cfg.evaluation`` and
the metrics of ``cfg.metrics``.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, open_dict

from mtp.data.precompute import SPLITS, check_complete
from mtp.data.store import read_manifest
from mtp.evaluation import evaluate_model
from mtp.evaluation.ablation import StateAblation, split_ablation
from mtp.evaluation.loop import device_for
from mtp.evaluation.page import write_page
from mtp.hardware import eval_batch_size
from mtp.run.builders import (build_baseline, build_datamodule, build_lane_following, build_metrics, build_source,
                               ensure_dataset, model_from_checkpoint, run_config, set_mode_temperature)
from mtp.run.checkpoint_data import checkpoint_run
from mtp.run.checkpoints import CheckpointMismatch, load_checkpoint
from mtp.run.configs import dataset_spec, is_mix, plain, source_runs

log = logging.getLogger(__name__)


def evaluate(cfg: DictConfig) -> dict:
    """``eval.py``: a checkpoint (``ckpt_path``) or a baseline (``baseline``) on ``split``; the
    outputs land in ``paths.run_dir``."""
    out_dir = Path(cfg.paths.run_dir)
    if cfg.get("baseline") is not None:
        if cfg.get("ckpt_path"):
            raise ValueError("give either ckpt_path=<checkpoint> or baseline=<ukf|cv>, not both")
        shards = Path(cfg.shard_dir) if cfg.get("shard_dir") else None
        return evaluate_baseline(build_baseline(cfg.baseline), cfg, shards, out_dir, split=cfg.split)
    if not cfg.get("ckpt_path"):
        raise ValueError("ckpt_path=<run>/checkpoints/<file>.ckpt is required (or baseline=ukf / baseline=cv)")
    return evaluate_checkpoint(cfg.ckpt_path, cfg, out_dir, data=cfg.get("data"), shards=cfg.get("shard_dir"),
                               split=cfg.split)


def evaluate_checkpoint(ckpt_path, cfg: DictConfig, out_dir: Path, data: DictConfig | None = None,
                        shards=None, split: str = "test") -> dict:
    """Score a checkpoint. The model and raster setup come from the run config saved in it; ``data``
    (another data config, interpolated against the checkpoint's horizon) or ``shards`` (a
    precomputed folder whose raster config must match) swap the data. ``cfg`` gives
    ``evaluation``, ``metrics``, ``paths``, ``workers`` and ``overwrite``."""
    ckpt, saved = load_checkpoint(ckpt_path, cfg.get("trusted_targets") or ())
    model = set_mode_temperature(model_from_checkpoint(ckpt, saved, str(ckpt_path)), cfg.get("mode_temperature"))
    run = checkpoint_run(saved, cfg, data, shards)
    ablate, state_fields = split_ablation(cfg.get("ablate") or ())
    if ablate:      # a test-time ablation: the same model on rasters drawn without these layers
        with open_dict(run):
            run.raster.drop_layers = sorted(set(ablate) | set(run.raster.get("drop_layers") or ()))
    info = {"kind": "checkpoint", "target": saved.model._target_, "modes": int(saved.modes),
            "loss": saved.loss._target_, "label": str(saved.get("label") or "model"),
            "global_step": ckpt.get("global_step"), "checkpoint": str(Path(ckpt_path).resolve()),
            "dropped_layers": list(run.raster.get("drop_layers") or ()),
            "mode_temperature": float(getattr(model, "mode_temperature", 1.0)), "ablated_state": state_fields}
    lane_following = saved.raster.get("followed_lane", "none") != "none"
    if state_fields:   # ... and with these fields of its state input set to 0 (mtp.evaluation.ablation)
        if lane_following:
            raise ValueError(f"ablate: state fields ({', '.join(state_fields)}) are not left out of a lane-following "
                             f"checkpoint's candidates; ablate its raster layers only")
        model = StateAblation(model, state_fields)
    if lane_following:
        model, run, lf_info = _lane_following(model, saved, run, cfg)
        info.update(lf_info)
    return _evaluate(model, run, info, cfg, out_dir, split, check_raster=True, lane_following=lane_following)


def evaluate_baseline(model: torch.nn.Module, run: DictConfig, shards, out_dir: Path,
                      split: str = "test") -> dict:
    """Score a baseline on ``run``'s data (``shards`` if given — a folder, or a mix's ``{source:
    folder}`` — else ``run``'s own, precomputed if missing); ``run`` also gives ``label``,
    ``evaluation`` and ``metrics``."""
    info = {"kind": "baseline", "target": run.baseline._target_, "modes": int(model.modes),
            "label": str(run.get("label") or "baseline"), "checkpoint": None}
    run = run.copy()
    with open_dict(run):
        run.pop("hydra", None)
        if isinstance(shards, dict):      # a mix's folders (train.py: the ones it just ensured)
            for name, folder in shards.items():
                run.data.sources[name].store.dir = str(folder)
        elif shards is not None:
            if is_mix(run.data):
                raise ValueError("shard_dir names one dataset; a mix of sources takes data.sources.<name>.store.dir")
            run.data.store.dir = str(shards)
    return _evaluate(model, run, info, run, out_dir, split, check_raster=False)


def _lane_following(model, saved: DictConfig, run: DictConfig, cfg: DictConfig):
    """An LF checkpoint is scored on the plain split every other row uses (its raster without the
    lane layer), with candidate rasters rendered per sample and ``evaluation.lane_fallback``
    predicting the actors that have no candidate lane."""
    wrapper, lanes, label = build_lane_following(model, saved, run, cfg.evaluation.get("lane_fallback"),
                                                 cfg.get("trusted_targets") or ())
    return wrapper, run, {"kind": "lane_following", "modes": wrapper.modes, "fallback": label,
                          "max_candidates": lanes.max_candidates}


def check_shards(shard_dir: Path, run: DictConfig, check_raster: bool = True) -> dict:
    """The manifest of a complete dataset whose horizon (and raster config) fit ``run``."""
    manifest = read_manifest(shard_dir)
    if manifest is None:
        raise FileNotFoundError(f"{shard_dir}: no manifest.json (not a precomputed dataset)")
    if not manifest.get("complete"):
        raise ValueError(f"{shard_dir}: precompute did not finish; run it again to complete the dataset")
    check_complete(shard_dir, manifest)
    have_h, want_h = manifest["config"]["samples"]["horizon"], int(run.horizon)
    if have_h != want_h:
        raise CheckpointMismatch(f"{shard_dir}: the shards' horizon {have_h} does not match the model's {want_h}")
    if check_raster:
        have, want = manifest["config"]["raster"], dataset_spec(run).to_dict()["raster"]
        if have != want:
            raise CheckpointMismatch(f"{shard_dir}: the shards' raster config {have} does not match the checkpoint's "
                                     f"{want}; precompute with the checkpoint's raster config (leave shard_dir unset)")
    return manifest


def _evaluate(model, run: DictConfig, info: dict, cfg: DictConfig, out_dir: Path, split: str, check_raster: bool,
              lane_following: bool = False) -> dict:
    if split not in (*SPLITS, "all"):
        raise ValueError(f"split must be one of {', '.join(SPLITS)} or all, got '{split}'")
    settings = cfg.evaluation
    batch_size = eval_batch_size(settings.batch_size, device_for(str(settings.get("accelerator", "auto"))))
    with open_dict(run):
        run.data.loader.batch_size = batch_size
        run.data.loader.num_workers = int(settings.num_workers)
    if is_mix(run.data):      # every source on its own, and their pool (mtp.evaluation.evaluate_sources)
        if lane_following:
            raise ValueError("a lane-following checkpoint is evaluated on one source at a time (data=<name>), not on "
                             f"the mix {', '.join(run.data.sources)}")
        runs = source_runs(run)
        datamodules = {name: setup_datamodule(r, settings, check_raster) for name, r in runs.items()}
        with open_dict(run):
            run.data.samples.turn_threshold_deg = next(iter(runs.values())).data.samples.turn_threshold_deg
        metrics = build_metrics(cfg.metrics, run)
        out = evaluate_model(model, datamodules, metrics, plain(settings), out_dir, split=split,
                             info={**info, "config": run_config(run)})
        if (settings.get("report") or {}).get("html", False):
            for name, s in out["sources"].items():
                if s.get("samples"):
                    write_page(Path(out_dir) / "sources" / name)
            write_page(Path(out_dir))
        return out
    datamodule = setup_datamodule(run, settings, check_raster)
    if lane_following:
        base = datamodule.datasets[split]
        datamodule.datasets[split] = model.dataset(base, build_source(run.data, cfg.get("trusted_targets") or ()))
        # every sample brings up to K candidate rasters: keep the rasters per batch near batch_size
        datamodule.eval_batch_size = max(1, batch_size // info["max_candidates"])
    metrics = build_metrics(cfg.metrics, run)
    info = {**info, "config": run_config(run)}
    how = plain(settings)
    if (settings.get("report") or {}).get("world", False) and not lane_following:
        how["load_scene"] = _scene_loader(run, cfg)
    out = evaluate_model(model, datamodule, metrics, how, out_dir, split=split, info=info)
    if (settings.get("report") or {}).get("html", False):
        tick = time.perf_counter()
        page = write_page(Path(out_dir))
        log.info("results page: %s (%.1f MB, %.1f s)", page, page.stat().st_size / 1e6, time.perf_counter() - tick)
    if lane_following:
        counts = out["lane_following"]
        log.info("LF: %d samples with a candidate lane, %d predicted by the fallback (%s)",
                 counts["with_candidates"], counts["without_candidates"], info["fallback"])
    return out


def _scene_loader(run: DictConfig, cfg: DictConfig):
    """scene id -> Scene of the evaluated data, its source built at the first call — or None where reading
    it would read a dataset folder the command did not name (a checkpoint's own data config), so the
    results page draws no world-frame pictures there."""
    if cfg.get("data") is None and run.data.get("source", {}).get("root") is not None:
        return None
    cache = {}

    def load(scene_id: str):
        if "source" not in cache:
            cache["source"] = build_source(run.data, cfg.get("trusted_targets") or ())
        return cache["source"].load(scene_id)
    return load


def setup_datamodule(run: DictConfig, settings, check_raster: bool):
    """The set-up DataModule of a single-source ``run`` (a run config: a checkpoint's config with the
    evaluated data in it, :func:`mtp.run.checkpoint_data.checkpoint_run`), its shards precomputed if missing
    and checked against the run (``check_raster``: the raster geometry too); ``settings`` is the
    ``evaluation`` config (its ``progress``). The labels' turn threshold of ``run`` is set to the one
    the shards were cut with. Used by ``eval.py`` and by scripts that score a checkpoint batch by batch."""
    shards = Path(run.data.store.dir) if run.data.store.get("dir") else ensure_dataset(run, progress=settings.progress)
    manifest = check_shards(shards, run, check_raster=check_raster)
    with open_dict(run):
        run.data.samples.turn_threshold_deg = manifest["config"]["samples"]["turn_threshold_deg"]
    datamodule = build_datamodule(run, shards)
    datamodule.setup()
    return datamodule
