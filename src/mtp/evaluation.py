"""Evaluate a checkpoint or a baseline on a precomputed split: metrics, tables, calibration plot.

A checkpoint is rebuilt from the run config saved inside it (model, loss, raster setup); only the
data may be swapped. A baseline (``model=ukf`` / ``model=cv``) needs no checkpoint and runs
through the same path, so tables can mix them. Every run directory gets ``metrics.json``,
``tables.md`` (the paper's Table I and II layouts) and ``calibration.png``.
"""
from __future__ import annotations

import contextlib
import inspect
import logging
import time
from pathlib import Path

import torch
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from mtp.calibration import ManeuverCalibration, ModeCalibration
from mtp.config import build_datamodule, dataset_spec, ensure_dataset
from mtp.lane_following import LaneFollowingModel
from mtp.lanes import LaneConfig
from mtp.losses import DisplacementDistance
from mtp.metrics import TrajectoryMetrics
from mtp.store import atomic_write_json, atomic_write_text, read_manifest
from mtp.tables import model_label, table1, table2
from mtp.training import build_model, output_dir, run_config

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
    _set_loader(run, cfg)
    return run


def _set_loader(run: DictConfig, cfg: DictConfig) -> None:
    run.data.loader.batch_size = cfg.batch_size
    run.data.loader.num_workers = cfg.num_workers
    run.workers, run.overwrite = cfg.workers, cfg.overwrite
    if cfg.get("shard_dir"):
        run.data.store.dir = cfg.shard_dir


def check_shards(shard_dir: Path, run: DictConfig, check_raster: bool = True) -> dict:
    """The shards' manifest, after checking that they match what the model was built for."""
    manifest = read_manifest(shard_dir)
    if manifest is None:
        raise FileNotFoundError(f"{shard_dir}: no manifest.json (not a precomputed dataset)")
    if not manifest.get("complete"):
        raise ValueError(f"{shard_dir}: precompute did not finish; run it again to complete the dataset")
    have_h, want_h = manifest["config"]["samples"]["horizon"], int(run.horizon)
    if have_h != want_h:
        raise CheckpointMismatch(f"{shard_dir}: the shards' horizon {have_h} does not match the model's {want_h}")
    if check_raster:
        have, want = manifest["config"]["raster"], dataset_spec(run).to_dict()["raster"]
        if have != want:
            raise CheckpointMismatch(f"{shard_dir}: the shards' raster config {have} does not match the checkpoint's "
                                     f"{want}; precompute with the checkpoint's raster config (leave shard_dir unset)")
    return manifest


def build_baseline(node: DictConfig) -> torch.nn.Module:
    """A baseline from its config. Keys it does not take (training settings that an experiment
    preset sets on ``model``, e.g. ``model.lr``) are dropped with a log line, so a preset and a
    baseline can share one sweep."""
    kwargs = OmegaConf.to_container(node, resolve=True)
    cls = get_class(kwargs.pop("_target_"))
    params = inspect.signature(cls.__init__).parameters
    ignored = sorted(k for k in kwargs if k not in params)
    if ignored:
        log.info("%s takes no %s; ignored", cls.__name__, ", ".join(f"model.{k}" for k in ignored))
    return cls(**{k: v for k, v in kwargs.items() if k in params})


def build_evaluated(cfg: DictConfig):
    """(model, run config, description) for a checkpoint (``ckpt_path``) or a baseline (``model``)."""
    if cfg.get("model") is not None:
        if cfg.get("ckpt_path"):
            raise ValueError("give either ckpt_path=<checkpoint> or model=<baseline>, not both")
        run = OmegaConf.create(run_config(cfg))
        _set_loader(run, cfg)
        model = build_baseline(cfg.model)
        return model, run, {"kind": "baseline", "target": cfg.model._target_, "modes": model.modes,
                            "label": model_label(OmegaConf.to_container(run, resolve=True))}
    if not cfg.get("ckpt_path"):
        raise ValueError("ckpt_path=<run>/checkpoints/<file>.ckpt is required (or model=ukf / model=cv for a baseline)")
    ckpt, saved = load_checkpoint(cfg.ckpt_path)
    run = eval_config(cfg, saved)
    model = build_model(run, OmegaConf.to_container(saved))
    model.load_state_dict(ckpt["state_dict"])
    info = {"kind": "checkpoint", "target": saved.model._target_, "modes": int(saved.modes),
            "loss": saved.loss._target_, "label": model_label(OmegaConf.to_container(saved)),
            "global_step": ckpt.get("global_step")}
    if saved.raster.get("followed_lane", "none") != "none":
        return _lane_following(cfg, model, saved, run, info)
    return model, run, info


def _lane_following(cfg: DictConfig, model, saved: DictConfig, run: DictConfig, info: dict):
    """An LF checkpoint is scored on the plain test split every other row uses (its raster without
    the lane layer), with candidate rasters rendered per sample and ``lane_fallback`` predicting the
    actors that have no candidate lane."""
    lane_raster = dataset_spec(saved).raster
    lanes = LaneConfig(**OmegaConf.to_container(saved.data.lanes or {}, resolve=True))
    run.raster.followed_lane, run.raster.channels = "none", 3   # RGB; channel mode drew the lane as a 4th
    run.data.lanes = None
    fallback, fallback_label = build_fallback(str(cfg.get("lane_fallback") or "cv"), run)
    wrapper = LaneFollowingModel(model, fallback, lane_raster, lanes)
    info.update(kind="lane_following", modes=wrapper.modes, fallback=fallback_label,
                max_candidates=lanes.max_candidates)
    return wrapper, run, info


def build_fallback(spec: str, run: DictConfig) -> tuple[torch.nn.Module, str]:
    """The model for actors without a candidate lane: ``cv`` / ``ukf`` (a baseline) or an MTP
    checkpoint trained on the same raster setup as ``run`` (the LF raster without its lane layer)."""
    from mtp.cli import REPO_ROOT

    if spec in ("cv", "ukf"):
        node = OmegaConf.load(REPO_ROOT / "conf" / "model" / f"{spec}.yaml")
        del node["defaults"]
        node.horizon = int(run.horizon)
        return build_baseline(node), spec.upper()
    ckpt, saved = load_checkpoint(spec)
    want, have = OmegaConf.to_container(run.raster, resolve=True), OmegaConf.to_container(saved.raster, resolve=True)
    if have != want or int(saved.horizon) != int(run.horizon):
        raise CheckpointMismatch(f"lane_fallback: '{spec}' was trained with raster {have} and horizon {saved.horizon}; "
                                 f"the lane-following model's plain rasters are {want} with horizon {run.horizon}")
    model = build_model(saved, None)
    model.load_state_dict(ckpt["state_dict"])
    return model, model_label(OmegaConf.to_container(saved))


def _device(accelerator: str) -> torch.device:
    if accelerator in ("auto", "gpu", "cuda"):
        if torch.cuda.is_available():
            return torch.device("cuda")
        if accelerator != "auto":
            raise ValueError(f"accelerator={accelerator}: no CUDA device here")
    return torch.device("cpu")


class Evaluation:
    """Every metric of one evaluation, updated batch by batch."""

    def __init__(self, model: torch.nn.Module, horizon: int, modes: int, min_prob: float, turn_threshold_deg: float,
                 bins: int, ks):
        loss = getattr(model, "loss", None)
        distance = getattr(loss, "distance", None) or DisplacementDistance()   # the model's own m*
        self.trajectory = TrajectoryMetrics(horizon, min_prob, ks=ks, modes=modes)
        self.modes = ModeCalibration(distance, bins)
        self.maneuvers = ManeuverCalibration(bins, turn_threshold_deg)

    def to(self, device):
        for m in (self.trajectory, self.modes, self.maneuvers):
            m.to(device)
        return self

    def update(self, pred: dict, batch: dict) -> None:
        traj, logits = pred["traj"].float(), pred["logits"].float()
        future, mask = batch["future"], batch["future_valid"]
        self.trajectory.update(traj, logits, future, mask, batch["maneuver"])
        self.modes.update(traj, logits, future, mask, pred.get("mode_valid"))
        self.maneuvers.update(traj, logits, batch["maneuver"], batch["maneuver_probs"])

    def compute(self) -> dict:
        out = self.trajectory.compute()
        out["calibration"] = {"modes": self.modes.compute(), "maneuvers": self.maneuvers.compute()}
        return out


def _to(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


@torch.inference_mode()
def run_inference(model, loader, evaluation: Evaluation, device, precision: str, channels_last: bool = True,
                  progress: bool = True) -> int:
    """Batched forward passes over ``loader``; returns the number of samples seen."""
    model.eval().to(device)
    if channels_last:  # a memory layout, the same model; faster on CPU
        for m in model.modules():
            if "channels_last" in getattr(m, "hparams", {}):
                m.hparams.channels_last = True
                m.to(memory_format=torch.channels_last)
    evaluation.to(device)
    if precision == "auto":
        precision = "bf16" if device.type == "cpu" else "32"
    if precision not in ("32", "bf16"):
        raise ValueError(f"precision must be auto, 32 or bf16, got '{precision}'")
    autocast = (torch.autocast(device.type, dtype=torch.bfloat16) if precision == "bf16"
                else contextlib.nullcontext())
    extra = getattr(model, "extra_inputs", ())   # batch fields a model takes besides raster and state
    seen = 0
    for batch in tqdm(loader, desc="evaluate", unit="batch", disable=not progress, dynamic_ncols=True):
        batch = _to(batch, device)
        with autocast:
            pred = model(batch["raster"], batch["state"], *(batch[k] for k in extra))
        evaluation.update(pred, batch)
        seen += len(batch["state"])
    return seen


def evaluate(cfg: DictConfig) -> dict:
    """Evaluate and write ``metrics.json``, ``tables.md`` and ``calibration.png`` in the run dir."""
    if cfg.split not in ("train", "val", "test"):
        raise ValueError(f"split must be train, val or test, got '{cfg.split}'")
    model, run, info = build_evaluated(cfg)
    shard_dir = Path(run.data.store.dir) if cfg.get("shard_dir") else ensure_dataset(run)
    manifest = check_shards(shard_dir, run, check_raster=info["kind"] != "baseline")
    datamodule = build_datamodule(run, shard_dir)
    datamodule.setup()
    if info["kind"] == "lane_following":
        datamodule.datasets[cfg.split] = model.dataset(datamodule.datasets[cfg.split], instantiate(run.data.source))
        # every sample brings up to K candidate rasters: keep the rasters per batch near batch_size
        datamodule.eval_batch_size = max(1, int(cfg.batch_size) // info["max_candidates"])
    n = len(datamodule.datasets[cfg.split])
    if n == 0:
        raise ValueError(f"{shard_dir}: the {cfg.split} split has no samples")
    evaluation = Evaluation(model, int(run.horizon), info["modes"], float(cfg.min_prob),
                            float(manifest["config"]["samples"]["turn_threshold_deg"]), int(cfg.calibration_bins),
                            tuple(cfg.ks))
    start = time.perf_counter()
    seen = run_inference(model, datamodule.loader(cfg.split, training=False), evaluation, _device(cfg.accelerator),
                         str(cfg.precision), bool(cfg.channels_last), progress=bool(cfg.get("progress", True)))
    seconds = time.perf_counter() - start
    result = evaluation.compute()
    out = {"metrics": TrajectoryMetrics.summary(result), "model": info,
           "checkpoint": str(Path(cfg.ckpt_path).resolve()) if cfg.get("ckpt_path") else None,
           "split": cfg.split, "samples": seen, "shard_dir": str(shard_dir),
           "dataset": {"name": manifest["config"]["name"], "config_hash": manifest["config_hash"],
                       "source": manifest["config"]["source"], "split_samples": manifest["splits"][cfg.split]["samples"]},
           **result, "min_prob": float(cfg.min_prob), "seconds": round(seconds, 2),
           "samples_per_second": round(seen / max(seconds, 1e-9), 1),
           "config": OmegaConf.to_container(run, resolve=True)}
    if info["kind"] == "lane_following":
        out["lane_following"] = {**model.counts, "fallback": info["fallback"]}
        log.info("LF: %d samples with a candidate lane, %d predicted by the fallback (%s)",
                 model.counts["with_candidates"], model.counts["without_candidates"], info["fallback"])
    write_outputs(output_dir(), out)
    log.info("%s %s: %s", info["label"], cfg.split, out["metrics"])
    return out


def write_outputs(run_dir: Path, out: dict) -> None:
    from mtp.plots import plot_calibration

    atomic_write_json(run_dir / "metrics.json", out)
    label = out["model"]["label"]
    atomic_write_text(run_dir / "tables.md", f"# {label} — {out['dataset']['name']} {out['split']} "
                      f"({out['samples']} samples)\n\n## Table I\n\n{table1([(label, out)])}\n\n"
                      f"## Table II (displacement @6s per maneuver)\n\n{table2([(label, out)])}\n")
    plot_calibration(run_dir / "calibration.png", [(label, out)])
