"""Every factory: from a composed config (or a checkpoint) to the objects a run uses.

- :func:`build_model` (``instantiate(cfg.model)``, with the run config attached) and :func:`load_model`
  (checkpoint -> model and its run config, read as data and allow-listed by
  :mod:`mtp.run.checkpoints`): the only two ways a model is made; :func:`init_weights` puts another
  run's weights into a new one (fine-tuning, ``init_from``).
- :func:`build_source`, :func:`ensure_dataset`, :func:`build_datamodule`: the data (what a config's dataset is
  and where its shards go: :mod:`mtp.run.configs`; what a checkpoint's own data config may do:
  :mod:`mtp.run.checkpoint_data`).
- :func:`build_trainer`: Lightning's Trainer with the configured loggers and callbacks.
- :func:`build_baseline`, :func:`build_fallback`: predictors that need no training.
- :func:`build_metrics`: the evaluation metrics (``conf/metrics``), for validation and evaluation alike.

Configs come in as composed by Hydra (``DictConfig``); nothing here reads Hydra's global state.
"""
from __future__ import annotations

import logging
from pathlib import Path

import lightning as L
import torch
from hydra.errors import InstantiationException
from hydra.utils import instantiate as _hydra_instantiate
from lightning.pytorch.callbacks import LearningRateMonitor, ProgressBar
from omegaconf import DictConfig, OmegaConf, open_dict
from torchmetrics import MetricCollection

from mtp.data.datamodule import MixDataModule, MTPDataModule
from mtp.data.lanes import LaneConfig
from mtp.data.precompute import ensure, parse_slice
from mtp.data.validate import ValidatedSource, ValidationConfig
from mtp.hardware import trainer_precision
from mtp.models.baselines import BASELINES, create_baseline
from mtp.models.lane_following import LaneFollowingModel
from mtp.run.checkpoints import (CheckpointMismatch, check_targets, check_tensors, check_weights, config_differences,
                                 load_checkpoint, read_checkpoint)
from mtp.run.distributed import externally_launched_world, trainer_devices
from mtp.run.precision import measured_cpu_precision
from mtp.run.trackers import resume_kwargs
from mtp.run.configs import dataset_spec, is_mix, mix_weights, plain, shard_dir, source_runs

log = logging.getLogger(__name__)


def instantiate(node, **kwargs):
    """``hydra.utils.instantiate``, except that a ValueError, FileNotFoundError or ImportError raised in a
    constructor comes out as itself (its message names the config key), not wrapped by Hydra."""
    try:
        return _hydra_instantiate(node, **kwargs)
    except InstantiationException as e:
        cause = e.__cause__
        while isinstance(cause, InstantiationException) and cause.__cause__ is not None:
            cause = cause.__cause__
        if isinstance(cause, (ValueError, FileNotFoundError, ImportError)):
            raise cause from None
        raise


def run_config(cfg: DictConfig) -> dict:
    """The resolved run config as saved in checkpoints (without Hydra's own node)."""
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.pop("hydra", None)  # present when composed with return_hydra_config; not resolvable here
    return plain(cfg)


# --- models -------------------------------------------------------------------------------------

def build_model(cfg: DictConfig, config: dict | None = None):
    """The LightningModule of ``cfg.model`` (backbone, head, loss, optimizer, scheduler and
    validation metrics built from their nested configs); ``config`` is saved in its checkpoints."""
    model = instantiate(cfg.model)
    model.run_config = config   # not through instantiate: it would build the _target_s inside the run config
    return model


def load_model(path, trusted=()) -> tuple[torch.nn.Module, DictConfig]:
    """(model in eval mode with the checkpoint's weights, the run config it was trained with).
    ``trusted``: modules besides mtp's whose classes the checkpoint's config may build
    (:func:`mtp.run.checkpoints.check_targets`)."""
    ckpt, saved = load_checkpoint(path, trusted)
    return model_from_checkpoint(ckpt, saved, str(path)), saved


def set_mode_temperature(model: torch.nn.Module, value) -> torch.nn.Module:
    """``model`` with its mode logits divided by ``value`` out of training (``mode_temperature=T`` of eval,
    predict and export; None: the checkpoint's own, ``model.mode_temperature``, 1 where it predates it)."""
    if value is None:
        return model
    if not hasattr(model, "mode_temperature"):
        raise ValueError(f"mode_temperature: {type(model).__name__} predicts no mode probabilities to rescale")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
        raise ValueError(f"mode_temperature must be a number > 0 (the mode logits are divided by it), got {value!r}")
    model.mode_temperature = float(value)
    return model


def model_from_checkpoint(ckpt: dict, saved: DictConfig, source: str = "ckpt_path") -> torch.nn.Module:
    """The model of a loaded checkpoint (:func:`load_checkpoint`), in eval mode. Its backbone is
    built without pretrained weights (the checkpoint's replace them: nothing is downloaded or read).
    Weights that do not fit are one line naming the tensor and ``source`` (the file)."""
    build = saved.copy()
    with open_dict(build):
        if build.model.get("backbone") is not None and "pretrained" in build.model.backbone:
            build.model.backbone.pretrained = False
    model = build_model(build, plain(saved))
    check_weights(ckpt.get("state_dict"), model.state_dict(), source)
    model.load_state_dict(ckpt["state_dict"])
    return model.eval()


# What a checkpoint to fine-tune from must share with the new run (the weights' shapes and meaning).
INIT_KEYS = ("raster", "backbone", "model.inputs", "horizon")   # backbone: model.backbone's resolved copy
INIT_IGNORE = ("backbone.pretrained",)


def init_weights(model: torch.nn.Module, path, cfg: DictConfig) -> dict:
    """Fine-tuning (``init_from``): load the weights of checkpoint ``path`` — only its weights, read
    as data; its optimizer, schedule and step are not used and nothing of its config is built —
    into ``model``, the new run's fresh module. The raster, the backbone, the model's inputs and the
    horizon must agree (else :class:`CheckpointMismatch` names each difference). The backbone is
    always loaded; the head where every tensor's shape agrees, else it stays freshly initialised
    (e.g. another ``modes``, or a loss with covariances), and the returned record says so."""
    path = Path(path)
    ckpt = read_checkpoint(path)
    check_tensors(ckpt.get("state_dict"), f"init_from: {path}")   # the shapes are compared below, part by part
    diff = config_differences(ckpt["mtp_config"], run_config(cfg), keys=INIT_KEYS, ignore=INIT_IGNORE)
    if diff:
        raise CheckpointMismatch(f"init_from: {path} was trained with another raster, backbone, inputs or horizon: "
                                 f"{'; '.join(diff)} (its weights cannot start this run)")
    state, own = ckpt["state_dict"], model.state_dict()
    parts = {p: {k: v for k, v in state.items() if k.startswith(p + ".")} for p in ("backbone", "head")}
    wanted = {p: {k for k in own if k.startswith(p + ".")} for p in ("backbone", "head")}

    def mismatch(p):
        missing = sorted(wanted[p] - set(parts[p]))
        shapes = [f"{k} {tuple(parts[p][k].shape)} -> {tuple(own[k].shape)}" for k in sorted(wanted[p] & set(parts[p]))
                  if parts[p][k].shape != own[k].shape]
        return (missing and [f"missing {', '.join(missing[:3])}"]) or shapes

    if mismatch("backbone"):
        raise CheckpointMismatch(f"init_from: {path}: the backbone's weights do not fit: "
                                 f"{'; '.join(mismatch('backbone')[:3])}")
    head = mismatch("head")
    model.load_state_dict({**parts["backbone"], **({} if head else parts["head"])}, strict=False)
    saved = ckpt["mtp_config"]
    record = {"checkpoint": str(path.resolve()), "global_step": int(ckpt.get("global_step", 0)),
              "label": saved.get("label"), "data": (saved.get("data") or {}).get("name"),
              "loaded": ["backbone"] + ([] if head else ["head"])}
    if head:
        record["head"] = (f"re-initialised: modes {saved.get('modes')} -> {cfg.modes}"
                          if saved.get("modes") != cfg.modes else "re-initialised: " + "; ".join(head[:3]))
    log.info("init_from %s (%s, step %d): loaded %s%s", path, record["label"], record["global_step"],
             " and ".join(record["loaded"]), f"; head {record['head']}" if head else "")
    return record


def build_baseline(node: DictConfig) -> torch.nn.Module:
    """A baseline from its config (``conf/baseline``)."""
    return instantiate(node)


def build_fallback(spec: str, run: DictConfig, trusted=()) -> tuple[torch.nn.Module, str]:
    """The predictor for lane-following actors without a candidate lane: ``cv`` / ``ukf`` or an
    MTP checkpoint trained on ``run``'s raster setup (the LF raster without its lane layer) and
    horizon. Returns it with its label."""
    if spec in BASELINES:
        return create_baseline(spec, int(run.horizon)), spec.upper()
    model, saved = load_model(spec, trusted)
    want, have = plain(run.raster), plain(saved.raster)
    if have != want or int(saved.horizon) != int(run.horizon):
        raise CheckpointMismatch(f"lane_fallback: '{spec}' was trained with raster {have} and horizon {saved.horizon}; "
                                 f"the lane-following model's plain rasters are {want} with horizon {run.horizon}")
    return model, str(saved.get("label") or spec)


def build_lane_following(model: torch.nn.Module, saved: DictConfig, run: DictConfig, fallback: str = "cv",
                         trusted=()):
    """A lane-following checkpoint's model as one predictor (``LaneFollowingModel``: one mode per
    candidate lane, ``fallback`` — cv | ukf | an MTP checkpoint — for actors without one). ``run``
    (the checkpoint's config, perhaps with other data) becomes the plain setup in place: its raster
    without the lane layer (RGB), no lane settings. Returns (predictor, lane settings, fallback label)."""
    lanes = LaneConfig(**plain(saved.data.lanes or {}))
    with open_dict(run):
        run.raster.followed_lane, run.raster.channels = "none", 3   # channel mode drew the lane as a 4th
        run.data.lanes = None
    fallback_model, label = build_fallback(str(fallback or "cv"), run, trusted)
    wrapper = LaneFollowingModel(model, fallback_model, dataset_spec(saved).raster, lanes, fallback_label=label)
    return wrapper, lanes, label


def build_metrics(metrics: DictConfig, run: DictConfig) -> MetricCollection:
    """The metric collection of ``metrics`` (``conf/metrics``), its interpolations (``${horizon}``,
    ``${loss.distance}``, …) resolved against the run config ``run``."""
    ctx = run.copy()
    with open_dict(ctx):
        ctx.metrics = OmegaConf.to_container(metrics, resolve=False)
    return instantiate(ctx.metrics)


# --- data ---------------------------------------------------------------------------------------

def build_source(data, trusted=(), where: str = "data.source") -> ValidatedSource:
    """The scene source of a data config (a ``DictConfig`` or a plain dict read from a run's saved
    config), its scenes validated as precompute validated them. A config read from disk may only
    name mtp's classes (:func:`mtp.run.checkpoints.check_targets`)."""
    node = plain(data) if isinstance(data, DictConfig) else data
    if node.get("sources") is not None:
        raise ValueError(f"{where}: the run's data is a mix of {', '.join(node['sources'])}: name one source "
                         f"(data=<name> data.root=<dir>)")
    check_targets({"data": {"source": node["source"]}}, where, trusted)
    return ValidatedSource(instantiate(node["source"]), ValidationConfig(**(node.get("validation") or {})))


def ensure_dataset(cfg: DictConfig, progress: bool = True):
    """Precompute the shards for ``cfg`` unless a complete set is already on disk; returns their
    folder — for a mix, ``{source: folder}``, each source precomputed into its own folder.
    ``cfg.slice`` (``"i/n"``, precompute only): task i of n renders its slice and writes no manifest."""
    if is_mix(cfg.data):
        out = {}
        for name, run in source_runs(cfg).items():
            log.info("data.sources.%s: %s", name, run.data.name)
            out[name] = ensure_dataset(run, progress)
        return out
    out = shard_dir(cfg)
    ensure(dataset_spec(cfg), out, lambda: instantiate(cfg.data.source), workers=int(cfg.get("workers", 2)),
           overwrite=bool(cfg.get("overwrite", False)), progress=progress, verify=bool(cfg.get("verify", False)),
           strict=bool(cfg.data.get("strict", False)),
           max_failed_fraction=float(cfg.data.get("max_failed_fraction", 0.05)),
           part=parse_slice(cfg.get("slice")), max_plan_scenes=_optional_int(cfg.data.get("max_plan_scenes")))
    return out


def _optional_int(value) -> int | None:
    return None if value is None else int(value)


def build_datamodule(cfg: DictConfig, shards, **overrides) -> MTPDataModule:
    """The DataModule over ``shards`` (a folder, or ``{source: folder}`` of a mix: a
    :class:`MixDataModule` with the mix's weights) with ``cfg.data.loader``'s settings
    (``overrides`` win)."""
    kwargs = {**plain(cfg.data.loader), **overrides}
    if isinstance(shards, dict):
        return MixDataModule({k: str(v) for k, v in shards.items()}, weights=mix_weights(cfg.data),
                             epoch_samples=cfg.data.get("epoch_samples"), **kwargs)
    return MTPDataModule(str(shards), **kwargs)


# --- training -----------------------------------------------------------------------------------

def build_trainer(cfg: DictConfig, **overrides) -> L.Trainer:
    """Lightning's Trainer of ``cfg.trainer`` with ``cfg.logger`` and ``cfg.callbacks``;
    ``trainer.precision: auto`` resolved for this machine (:func:`mtp.hardware.trainer_precision`; on a CPU
    with native bf16 the faster for this model, measured once: :mod:`mtp.run.precision`)."""
    if "precision" not in overrides:
        # one process alone times the model; ranks of one run must agree, so several take the flags' answer
        devices = trainer_devices(cfg.trainer)
        alone = devices == 1 and int(cfg.trainer.get("num_nodes", 1) or 1) == 1 and externally_launched_world() <= 1
        overrides["precision"] = trainer_precision(cfg.trainer.get("precision", "32-true"),
                                                   cfg.trainer.get("accelerator", "auto"),
                                                   probe=(lambda: measured_cpu_precision(cfg, build_model)) if alone
                                                   else None)
    run_dir = Path(str(cfg.paths.get("run_dir", ".")))   # a resumed run continues its tracker runs
    loggers = [instantiate(c, **resume_kwargs(c, run_dir)) for c in (cfg.get("logger") or {}).values()]
    callbacks = [instantiate(c) for c in (cfg.get("callbacks") or {}).values()]
    # Lightning refuses a bar callback without a bar, and an LR monitor without a logger.
    if not cfg.trainer.get("enable_progress_bar", True):
        callbacks = [c for c in callbacks if not isinstance(c, ProgressBar)]
    if not loggers:
        callbacks = [c for c in callbacks if not isinstance(c, LearningRateMonitor)]
    return instantiate(cfg.trainer, logger=loggers or False, callbacks=callbacks, **overrides)
