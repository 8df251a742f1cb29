"""Training orchestration: check the config, precompute if needed, fit, test the checkpoint."""
from __future__ import annotations

import contextlib
import csv
import fcntl
import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch
from omegaconf import DictConfig

from mtp.data.store import atomic_write_json, atomic_write_text, read_manifest
from mtp.hardware import accelerator_type, hardware_record, trainer_precision
from mtp.models.module import with_run_length
from mtp.run.builders import (build_baseline, build_datamodule, build_metrics, build_model, build_trainer,
                               ensure_dataset, init_weights, instantiate, run_config)
from mtp.run.configs import dataset_spec, mix_weights, source_runs
from mtp.run import record
from mtp.run.callbacks import ModelCheckpoint
from mtp.run.checkpoints import CheckpointMismatch, check_weights, config_differences, read_checkpoint
from mtp.run.distributed import ProcessGroupScope, check_trainer, is_launch_leader
from mtp.run.evaluate import evaluate_baseline, evaluate_checkpoint
from mtp.run.precheck import precheck
from mtp.run.trackers import TrackerRecord, finish_trackers, prepare_trackers

log = logging.getLogger(__name__)


def check_config(cfg: DictConfig) -> None:
    """Impossible settings fail here with the field's name, before anything heavy starts: what
    :func:`mtp.run.precheck.precheck` checks, the values below, and everything the data, raster,
    loss and metric constructors check (they are built once here, which costs milliseconds: a source reads
    its recordings when first asked for scenes, not when built)."""
    precheck(cfg)                          # what the config alone shows (the entry points ran it already)
    if not cfg.get("label"):
        raise ValueError("label: every run needs a row label (set by loss/method configs, or label=<name>)")
    check_trainer(cfg.trainer)             # devices that exist, a launcher for num_nodes, gloo for CPU DDP
    trainer_precision(cfg.trainer.get("precision", "32-true"), cfg.trainer.get("accelerator", "auto"))
    rates = {}
    for name, run in source_runs(cfg).items():   # a mix: every source, and that they agree
        dataset_spec(run)                  # samples, raster (sizes, actor_position, followed lane), store
        source = instantiate(run.data.source)   # the source's own settings (a dataset folder must exist)
        rates[name] = float(getattr(source, "dt", 0.1))
    if len(set(rates.values())) > 1:
        raise ValueError(f"data.sources cannot be mixed: their time steps differ "
                         f"({', '.join(f'{k} {v} s' for k, v in rates.items())})")
    if cfg.data.get("sources") is None and cfg.data.get("train_on") is not None:
        raise ValueError(f"data.train_on={list(cfg.data.train_on)} needs a mix of sources (data=mix or data=mix_all), "
                         f"not data={cfg.data.name}")
    mix_weights(cfg.data)                  # data.train_on names sources of the mix
    build_metrics(cfg.metrics, cfg)
    if cfg.get("baseline") is not None:
        build_baseline(cfg.baseline)
    else:
        instantiate(cfg.loss)              # e.g. loss.distance.threshold_deg
        check_optimizer(cfg.model)         # e.g. model.optimizer.lr=-1


def check_optimizer(model: DictConfig) -> None:
    """The optimizer and scheduler partials of ``model`` built on one dummy parameter: torch's own
    checks (a negative learning rate, a zero step size) fail here, named, before any precompute."""
    param = [torch.nn.Parameter(torch.zeros(1))]
    try:
        optimizer = instantiate(model.optimizer)(param)
    except (ValueError, TypeError) as e:
        raise ValueError(f"model.optimizer: {e}") from None
    if model.get("scheduler") is not None:
        try:
            with_run_length(instantiate(model.scheduler), 1)(optimizer)     # the run's length is filled at fit
        except (ValueError, TypeError, ZeroDivisionError) as e:
            hint = (" (a setting made for another scheduler, e.g. a preset's step_size: leave it out with "
                    "~model.scheduler.<key>)" if "unexpected keyword" in str(e) else "")
            raise ValueError(f"model.scheduler: {e}{hint}") from None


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
    return {k: v for k, v in config.items() if k not in ("paths", "ckpt_path", "workers", "threads", "overwrite")}


def train(cfg: DictConfig) -> dict:
    """Precompute if needed, fit, evaluate on the test split if asked, and write
    ``train_metrics.json`` into the run directory ``paths.run_dir``. A run directory that already
    holds this finished run is skipped; one that holds an interrupted run resumes from its
    ``last.ckpt``. A baseline (``baseline=ukf|cv``, e.g. ``method=ukf``) has nothing to fit and is
    evaluated on the test split."""
    check_config(cfg)
    prepare_trackers(cfg)                  # a tracking URI that cannot work: one line, before any work
    run_dir = Path(cfg.paths.run_dir)
    with run_folder_lock(run_dir):
        return _train(cfg, run_dir)


RUN_LOCK = ".mtp-train.lock"


@contextlib.contextmanager
def run_folder_lock(run_dir: Path):
    """Hold ``<run_dir>/.mtp-train.lock`` (an exclusive ``flock``, released when the process ends,
    however it ends) while a training runs there: a second training into the same folder is refused
    in one line instead of both writing one ``last.ckpt``. DDP ranks Lightning starts run in the
    leader's folder under its lock and take none."""
    if not is_launch_leader():
        yield
        return
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / RUN_LOCK, "a") as f:          # "a": never truncates
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise FileExistsError(f"hydra.run.dir={run_dir}: another training is running in this folder; wait for "
                                  f"it to end (then the same command resumes or skips it), or choose another "
                                  f"hydra.run.dir") from None
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _train(cfg: DictConfig, run_dir: Path) -> dict:
    done = finished_run(run_dir, cfg)
    if done is not None:
        log.info("%s already holds this finished run; skipping it", run_dir)
        return done
    L.seed_everything(cfg.seed, workers=True)
    # The model before the data: a config error surfaces before minutes of precompute. Precompute
    # draws nothing from the seeded generators, so the weights are the same either way.
    model = build_model(cfg, run_config(cfg)) if cfg.get("baseline") is None else None
    resume = resume_point(cfg, run_dir, model.state_dict()) if model is not None else None
    init = None
    if cfg.get("init_from") and model is not None:
        if resume is None:
            init = init_weights(model, cfg.init_from, cfg)     # refused here, before any precompute
        else:
            log.info("resuming from %s: init_from=%s is not applied again (the checkpoint holds the weights)",
                     resume.ckpt_path, cfg.init_from)
    shards = ensure_dataset(cfg)
    summary = run_dir / "train_metrics.json"
    if cfg.get("baseline") is not None:
        record.commit()
        test = evaluate_baseline(build_baseline(cfg.baseline), cfg, shards, run_dir)
        result = {"metrics": {}, "global_step": 0, "best_checkpoint": None, "last_checkpoint": None,
                  "shard_dir": _shard_record(shards), "seed": cfg.seed, "test": test["metrics"]}
    else:
        result = _fit(cfg, model, shards, summary, resume)
        if "rank" in result:               # a DDP rank > 0: rank 0 tests and writes the summary
            return result
        if cfg.get("test_after_fit"):
            ckpt = result["best_checkpoint"] or result["last_checkpoint"]
            result["test"] = evaluate_checkpoint(ckpt, cfg, run_dir, data=cfg.data)["metrics"]   # this run's data
    if init is not None:
        result["init_from"] = init
    result.update(config=run_config(cfg), complete=True)
    atomic_write_json(summary, result)
    finish_trackers(cfg, run_dir, result)   # test metrics and the run's files into the tracker run
    return result


def _shard_record(shards) -> str | dict:
    """The shard folder (or a mix's ``{source: folder}``) as JSON."""
    return {k: str(v) for k, v in shards.items()} if isinstance(shards, dict) else str(shards)


def _check_mix_splits(shards: dict, weights: dict) -> None:
    """A mix trains on the sources of positive weight: together they need train and val samples."""
    trained = [k for k in shards if weights.get(k) is None or weights[k] > 0]
    if not trained:
        raise ValueError(f"data.sources: every source has weight 0 ({', '.join(shards)}); nothing to train on")
    for split in ("train", "val"):
        n = sum(read_manifest(shards[k])["splits"][split]["samples"] for k in trained)
        if n == 0:
            raise ValueError(f"data.sources: the {split} splits of {', '.join(trained)} (the trained sources) hold no "
                             f"samples together; add scenes or sources, or change data.split.ratios")


def _check_splits(shards: Path) -> None:
    """Training needs samples in train and val: a dataset without them is an error, not a run."""
    manifest = read_manifest(shards)
    splits = manifest["splits"]
    no_scenes = [s for s in ("train", "val") if splits[s]["scenes"] == 0]
    if no_scenes and (manifest.get("config") or {}).get("split", {}).get("official"):
        held = ", ".join(f"{s} {c['scenes']}" for s, c in splits.items())
        raise ValueError(f"{shards}: the {' and '.join(no_scenes)} split{'s' if len(no_scenes) > 1 else ''} of the "
                         f"source's own split (data.split.official=true: {held} scenes) "
                         f"{'hold' if len(no_scenes) > 1 else 'holds'} no scenes: its recordings (or folders) are too "
                         f"few to fill train, val and test (INTERACTION: 3 or more recordings per location); split by "
                         f"scene instead with data.split.official=false, or add recordings")
    if no_scenes:
        total = sum(c["scenes"] for c in splits.values())
        raise ValueError(f"{shards}: the {' and '.join(no_scenes)} split{'s' if len(no_scenes) > 1 else ''} of this "
                         f"dataset {'hold' if len(no_scenes) > 1 else 'holds'} no scenes: the split by scene "
                         f"(data.split, docs/DATA.md 'Splits') cannot fill "
                         f"train, val and test from {total} usable scene{'s' if total != 1 else ''}; use at least 3 "
                         f"scenes (data.max_scenes, data.source.num_scenes), or change data.split.ratios")
    empty = [s for s in ("train", "val") if splits[s]["samples"] == 0]
    if empty:
        counts = ", ".join(f"{s} {c['samples']} samples from {c['scenes']} scenes" for s, c in splits.items())
        raise ValueError(f"{shards}: the {' and '.join(empty)} split{'s' if len(empty) > 1 else ''} of this dataset "
                         f"hold no samples ({counts}); check data.samples (e.g. a horizon longer than the "
                         f"dataset's future) and the manifest's skipped_scenes")


@dataclass(frozen=True)
class Resume:
    """Where a training resumes: ``ckpt_path`` (a checkpoint already read and checked) at global ``step``;
    ``in_place``: it is this run folder's own ``checkpoints/last.ckpt`` (an interrupted run, or a finished one
    trained on), not a checkpoint named by ``ckpt_path=``."""

    ckpt_path: str
    step: int
    in_place: bool

    @property
    def continues_log(self) -> bool:
        """Whether the folder's ``metrics.csv`` goes on (its rows from ``step`` on are logged again) rather
        than starting afresh."""
        return self.in_place

    @property
    def owns_checkpoints(self) -> bool:
        """Whether the checkpoints already in the folder are this run's (their bookkeeping is kept)."""
        return self.in_place


def resume_point(cfg: DictConfig, run_dir: Path, own: dict | None = None) -> Resume | None:
    """Where to resume from — ``ckpt_path``, else the run folder's ``checkpoints/last.ckpt`` — or None; read
    and checked (:func:`check_resume`; ``own``: the built model's ``state_dict()``, which its weights must
    fit) before anything heavy starts."""
    interrupted = run_dir / "checkpoints" / "last.ckpt"
    ckpt_path = cfg.get("ckpt_path")
    auto = ckpt_path is None and interrupted.is_file()
    if auto:
        ckpt_path = str(interrupted)
    if not ckpt_path:
        return None
    return Resume(str(ckpt_path), check_resume(Path(ckpt_path), cfg, auto, own), auto)


def check_resume(ckpt_path: Path, cfg: DictConfig, interrupted: bool, own: dict | None = None) -> int:
    """Refuse to resume from a checkpoint that cannot be read, was trained with another model or
    data config, or (``own``: the model's ``state_dict()``) whose weights do not fit; returns its
    global step."""
    try:
        ckpt = read_checkpoint(ckpt_path)
    except ValueError as e:
        if interrupted:   # the run folder's own last.ckpt, e.g. cut short by a full disk
            raise ValueError(f"{e}; this run folder's last checkpoint is unusable: delete it (or the whole folder) to "
                             f"start the run afresh, or pass ckpt_path=<another checkpoint>") from None
        raise
    # Nothing of the checkpoint's saved config is built on resume (the run's own config is): its
    # weights and loop state are read as data, and the two configs are compared.
    diff = config_differences(ckpt["mtp_config"], run_config(cfg))
    if diff:
        raise CheckpointMismatch(f"{ckpt_path}: cannot resume, it was trained with another config: {'; '.join(diff)} "
                                 f"(start in another run folder, or set these back)")
    if own is not None:
        check_weights(ckpt.get("state_dict"), own, str(ckpt_path))
    return int(ckpt.get("global_step", 0))


def _fit(cfg: DictConfig, model, shards, summary: Path, resume: Resume | None) -> dict:
    if isinstance(shards, dict):
        _check_mix_splits(shards, mix_weights(cfg.data))
    else:
        _check_splits(shards)
    record.commit()                        # known to run: Hydra's record of this run replaces the folder's
    datamodule = build_datamodule(cfg, shards)
    leader = is_launch_leader()      # DDP ranks > 0 leave the run folder to rank 0
    if resume is not None and resume.continues_log and leader:
        log.info("resuming the run in %s from %s (step %d)", summary.parent, resume.ckpt_path, resume.step)
        _trim_csv(summary.parent / "metrics.csv", resume.step)
    elif leader:          # a fresh run in this folder: an old log is not its own
        (summary.parent / "metrics.csv").unlink(missing_ok=True)
    if leader:
        summary.unlink(missing_ok=True)  # a resumed run in the same directory must not read the old one
    trainer = build_trainer(cfg)
    for callback in trainer.callbacks:    # a moved or copied run folder keeps its checkpoints' bookkeeping
        if isinstance(callback, ModelCheckpoint):
            callback.own_folder = resume is not None and resume.owns_checkpoints
    hardware = hardware_record(accelerator_type(cfg.trainer.get("accelerator", "auto")), str(trainer.precision))
    trainer.callbacks.append(RunSummary(summary, shard_dir=_shard_record(shards), seed=cfg.seed, hardware=hardware))
    trainer.callbacks.append(TrackerRecord(summary.parent, run_config(cfg)))
    with ProcessGroupScope():        # the next job of a multirun starts its own ranks
        trainer.fit(model, datamodule, ckpt_path=None if resume is None else resume.ckpt_path, weights_only=True)
    if not trainer.is_global_zero:
        return {"global_step": trainer.global_step, "metrics": {}, "rank": trainer.global_rank}
    result = json.loads(summary.read_text())
    log.info("training done: %s", json.dumps(result["metrics"]))
    return result



def _trim_csv(path: Path, step: int) -> None:
    """Keep the rows of ``metrics.csv`` logged before ``step``, the global step of the checkpoint
    resumed from. A row's ``step`` is the global step when it was logged, so the batch trained from
    that checkpoint logs at ``step`` itself: rows at ``step`` or later were written after the
    checkpoint (a run killed mid-interval) and are logged again by the resumed run."""
    if not path.is_file():
        return
    with open(path, newline="") as f:
        reader = csv.DictReader(f)
        fields = reader.fieldnames
        rows = [r for r in reader if not r.get("step") or int(float(r["step"])) < step]
    if fields:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        atomic_write_text(path, buf.getvalue())


def objective(cfg: DictConfig, result: dict) -> float | None:
    """``optimized_metric`` of a finished run (the last validation's value), default ``val/ade``."""
    key = cfg.get("optimized_metric") or "val/ade"
    metrics = result.get("metrics") or {}
    if key not in metrics:
        if cfg.get("optimized_metric") and "rank" not in result and cfg.get("baseline") is None:
            raise ValueError(f"optimized_metric={key}: the run logged no such metric (it has "
                             f"{', '.join(sorted(k for k in metrics if k.startswith('val/'))[:8]) or 'no val/ metrics'}"
                             " ...)")
        return None
    return float(metrics[key])

