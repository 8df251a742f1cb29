"""One evaluation: a predictor over one split, its metrics, and the files of a run directory.

:func:`evaluate_model` is the one evaluation routine (``eval.py`` and test-after-fit both end
here): batched forward passes over a DataModule split, every metric of a
:class:`torchmetrics.MetricCollection` updated per batch, and ``metrics.json``, ``tables.md`` (the
paper's Table I and II layouts) and ``calibration.png`` written into the run directory.

A predictor is any ``nn.Module`` whose ``forward(raster, state, *extra)`` returns ``traj``
(B, M, H, 2) and ``logits`` (B, M) (optionally ``mode_valid`` (B, M)); ``extra_inputs`` names the
batch fields it takes besides raster and state, and an ``evaluation_notes()`` method may add
entries to ``metrics.json``.

``evaluation.group_by`` (a regular expression on every sample's scene id, its first group naming the
sample's group: INTERACTION's ``LOCATION_OF_SCENE`` names the location) also scores every group on
its own in the same pass, into ``<run dir>/groups/<group>/`` and the ``groups`` entry of
``metrics.json`` (``{group: {samples, metrics}}``, the pattern in ``group_by``) — the numbers of an evaluation of that
group's samples alone.
"""
from __future__ import annotations

import contextlib
import logging
import re
import time
from pathlib import Path

import torch
from torchmetrics import MetricCollection
from tqdm import tqdm

from mtp import metrics as M
from mtp.data.store import atomic_write_json, atomic_write_text
from mtp.evaluation.plots import plot_calibration
from mtp.evaluation.records import SampleRecords, write_records
from mtp.evaluation.tables import difficulty_table, far_horizon, interpret_table, table1, table2
from mtp.hardware import eval_precision, hardware_record
from mtp.models.fusion import batch_norm_folded

log = logging.getLogger(__name__)


def device_for(accelerator: str) -> torch.device:
    """``auto`` (CUDA when there is one), ``gpu`` / ``cuda`` or ``cpu``."""
    if accelerator in ("auto", "gpu", "cuda"):
        if torch.cuda.is_available():
            return torch.device("cuda")
        if accelerator != "auto":
            raise ValueError(f"evaluation.accelerator={accelerator}: no CUDA device here")
        return torch.device("cpu")
    if accelerator != "cpu":
        raise ValueError(f"evaluation.accelerator must be auto, cpu, gpu or cuda, got '{accelerator}'")
    return torch.device("cpu")


def _to(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


def forward_batches(model: torch.nn.Module, loader, device: torch.device, precision: str = "auto",
                    channels_last: bool = True, progress: bool = True, desc: str = "evaluate",
                    fold_batch_norm: bool = True):
    """Yield ``(batch, prediction)`` for every batch of ``loader``, the batch on ``device``.

    ``precision``: ``auto`` (bf16 where ``device`` computes it natively, else 32:
    :func:`mtp.hardware.eval_precision`), ``32`` or ``bf16`` (the backbone under bf16 autocast; the
    head stays fp32). ``channels_last``: memory layout of every submodule that has
    ``set_channels_last`` (the same model; faster on CPU). ``fold_batch_norm``: predict with the batch norms
    folded into their convolutions (:func:`mtp.models.fusion.batch_norm_folded`: the same function up to float
    rounding; the model's own modules are back once the batches are done)."""
    model.eval().to(device)
    if channels_last:
        for m in model.modules():
            if hasattr(m, "set_channels_last"):
                m.set_channels_last(True)
    precision = eval_precision(precision, device)
    autocast = (torch.autocast(device.type, dtype=torch.bfloat16) if precision == "bf16"
                else contextlib.nullcontext())
    extra = getattr(model, "extra_inputs", ())
    with torch.inference_mode(), (batch_norm_folded(model) if fold_batch_norm else contextlib.nullcontext()):
        for batch in tqdm(loader, desc=desc, unit="batch", disable=not progress, dynamic_ncols=True):
            batch = _to(batch, device)
            with autocast:
                pred = model(batch["raster"], batch["state"], *(batch[k] for k in extra))
            yield batch, pred


class Groups:
    """Per-group copies of a metric collection: each batch's samples update the copy of the group
    their scene id names (``pattern``'s first group, :func:`re.search`). ``metrics`` must not have
    been updated yet (its copies start from its state)."""

    def __init__(self, pattern: str, metrics: MetricCollection):
        try:
            self.regex = re.compile(pattern)
        except re.error as e:
            raise ValueError(f"evaluation.group_by: '{pattern}' is not a regular expression ({e})") from None
        if self.regex.groups < 1:
            raise ValueError(f"evaluation.group_by: '{pattern}' has no group; its first (...) names a sample's group")
        self.pattern, self.blank = pattern, metrics.clone()
        self.metrics: dict[str, MetricCollection] = {}
        self.samples: dict[str, int] = {}
        self.seconds: dict[str, float] = {}

    def name(self, scene_id: str) -> str:
        found = self.regex.search(scene_id)
        if found is None or not found.group(1):
            raise ValueError(f"evaluation.group_by: scene id '{scene_id}' does not match '{self.pattern}' "
                             f"(expected a match whose first group names its group)")
        return found.group(1)

    def update(self, inputs: dict, scene_ids, seconds: float = 0.0) -> None:
        """``inputs``: :func:`mtp.metrics.inputs` of one batch; ``scene_ids``: its samples' scene ids;
        ``seconds``: the batch's time, shared among its groups by their sample counts."""
        names = [self.name(s) for s in scene_ids]
        for group in dict.fromkeys(names):
            rows = [i for i, n in enumerate(names) if n == group]
            if group not in self.metrics:
                self.metrics[group] = self.blank.clone().to(inputs["traj"].device)
                self.samples[group], self.seconds[group] = 0, 0.0
            index = torch.tensor(rows, device=inputs["traj"].device)
            self.metrics[group].update(**{k: v.index_select(0, index) for k, v in inputs.items()})
            self.samples[group] += len(rows)
            self.seconds[group] += seconds * len(rows) / max(len(names), 1)


def run_inference(model: torch.nn.Module, loader, metrics: MetricCollection, device: torch.device,
                  precision: str = "auto", channels_last: bool = True, progress: bool = True,
                  groups: Groups | None = None, records=None, fold_batch_norm: bool = True) -> int:
    """Batched forward passes over ``loader`` (:func:`forward_batches`), updating ``metrics`` (and
    ``groups``' copies by each sample's scene id, and the per-sample ``records``,
    :class:`~mtp.evaluation.records.SampleRecords`); returns the number of samples."""
    metrics.to(device)
    seen, tick = 0, time.perf_counter()
    for batch, pred in forward_batches(model, loader, device, precision, channels_last, progress,
                                       fold_batch_norm=fold_batch_norm):
        inputs = M.inputs(pred, batch)
        metrics.update(**inputs)
        if records is not None:
            records.update(batch, pred)
        if groups is not None:
            now = time.perf_counter()
            groups.update(inputs, batch["scene_id"], now - tick)
            tick = now
        seen += len(batch["state"])
    return seen


def evaluate_model(model: torch.nn.Module, datamodule, metrics: MetricCollection, settings: dict,
                   out_dir: Path, split: str = "test", info: dict | None = None) -> dict:
    """Evaluate ``model`` on ``split`` of a set-up ``datamodule`` and write ``metrics.json``,
    ``tables.md`` and ``calibration.png`` into ``out_dir``; returns what ``metrics.json`` holds.

    ``datamodule`` may also be ``{source: datamodule}`` (a mix, :func:`evaluate_sources`).
    ``settings``: ``accelerator``, ``precision``, ``channels_last``, ``progress``, ``fold_batch_norm`` (see
    :func:`forward_batches`). ``info``: what is evaluated — at least ``label`` (the row name) and
    ``modes`` — stored as ``metrics.json["model"]`` with anything else the caller adds (``config``,
    ``checkpoint``, …) at the top level."""
    if isinstance(datamodule, dict):
        return evaluate_sources(model, datamodule, metrics, settings, out_dir, split, info)
    info = dict(info or {})
    extra = {k: info.pop(k) for k in ("config", "checkpoint") if k in info}
    ds = datamodule.datasets[split]
    if len(ds) == 0:
        raise ValueError(f"{datamodule.shard_dir}: the {split} split has no samples")
    device = device_for(str(settings.get("accelerator", "auto")))
    precision = eval_precision(str(settings.get("precision", "auto")), device)
    groups = Groups(str(settings["group_by"]), metrics) if settings.get("group_by") else None
    report = settings.get("report") or {}
    records = (SampleRecords(_min_prob(metrics), 0.1, groups.name if groups is not None else None,
                             str(datamodule.manifest["config"]["name"])) if report.get("samples", False) else None)
    start = time.perf_counter()
    seen = run_inference(model, datamodule.loader(split, training=False), metrics, device, precision,
                         bool(settings.get("channels_last", True)), bool(settings.get("progress", True)), groups,
                         records, bool(settings.get("fold_batch_norm", True)))
    if groups is not None:
        extra.update(group_by=groups.pattern, groups=_write_groups(
            groups, Path(out_dir), str(datamodule.shard_dir), _dataset(datamodule, split), split, info, device,
            precision, extra))
    out = _record(metrics, seen, time.perf_counter() - start, str(datamodule.shard_dir), _dataset(datamodule, split),
                  split, info, device, precision, extra)
    if hasattr(model, "evaluation_notes"):
        out.update(model.evaluation_notes())
    if records is not None and len(records):
        tick = time.perf_counter()
        out["records"] = write_records(records, ds, datamodule.manifest["config"]["raster"], Path(out_dir),
                                       int(report.get("pictures_per_slice", 3)), load_scene=settings.get("load_scene"))
        out["records"]["seconds"] = round(time.perf_counter() - tick, 2)
    write_outputs(Path(out_dir), out)
    log.info("%s %s: %s", info.get("label"), split, out["metrics"])
    return out


def _min_prob(metrics: MetricCollection) -> float:
    """The paper's mode filter of the collection's trajectory metric (0.2 without one)."""
    for _, m in metrics.items(keep_base=True):
        if isinstance(m, M.TrajectoryMetrics):
            return float(m.min_prob)
    return 0.2


def _write_groups(groups: Groups, out_dir: Path, shard_dir: str, dataset: dict, split: str, info: dict, device,
                  precision, extra: dict) -> dict:
    """Every group's ``metrics.json`` / ``tables.md`` / ``calibration.png`` into ``out_dir/groups/<group>/``
    (its ``split_samples`` its own count); returns ``metrics.json``'s ``groups`` entry (the pattern is
    its ``group_by``)."""
    entry = {}
    for name in sorted(groups.metrics):
        if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", name):
            raise ValueError(f"evaluation.group_by: the group '{name}' is not a folder name (letters, digits, _ . -)")
        n = groups.samples[name]
        res = _record(groups.metrics[name], n, groups.seconds[name], shard_dir, {**dataset, "split_samples": n},
                      split, {**info, "group": name}, device, precision, extra)
        write_outputs(out_dir / "groups" / name, res)
        entry[name] = {"samples": n, "metrics": res["metrics"]}
    return entry


def _dataset(datamodule, split: str) -> dict:
    """``metrics.json["dataset"]`` of one precomputed dataset."""
    manifest = datamodule.manifest
    out = {"name": manifest["config"]["name"], "config_hash": manifest["config_hash"],
           "source": manifest["config"]["source"], "samples": manifest["config"].get("samples"),
           "split_samples": len(datamodule.datasets[split])}
    held = (manifest.get("source") or {}).get("held_out_locations_read")
    if held:           # read from locations kept out of training, tuning and selection (INTERACTION)
        out["held_out_locations_read"] = list(held)
    return out


def _record(metrics, seen: int, seconds: float, shard_dir, dataset: dict, split: str, info: dict, device, precision,
            extra) -> dict:
    """What ``metrics.json`` holds for an evaluation of ``seen`` samples."""
    results = M.compute(metrics)
    return {"metrics": M.summary(metrics, results), "results": results, "model": info, "split": split,
            "samples": seen, "shard_dir": shard_dir, "dataset": dataset,
            "seconds": round(seconds, 2), "samples_per_second": round(seen / max(seconds, 1e-9), 1),
            "hardware": hardware_record(device.type, precision), **extra}


def evaluate_sources(model: torch.nn.Module, datamodules: dict, metrics: MetricCollection, settings: dict,
                     out_dir: Path, split: str = "test", info: dict | None = None) -> dict:
    """A mix: every source's ``split`` evaluated on its own — each with its own loader, so its
    numbers equal a single-source evaluation of the same shards exactly — into
    ``out_dir/sources/<name>/`` (``metrics.json``, ``tables.md``, ``calibration.png``), and the pool
    of all into ``out_dir`` (its ``sources`` entry: each source's headline metrics, samples and
    shard folder). A source whose split is empty is noted, not an error; all empty is one."""
    if settings.get("group_by"):
        raise ValueError("evaluation.group_by scores the groups of one source; a mix is scored per source "
                         "already (sources/<name>/): leave group_by unset")
    info = dict(info or {})
    extra = {k: info.pop(k) for k in ("config", "checkpoint") if k in info}
    device = device_for(str(settings.get("accelerator", "auto")))
    precision = eval_precision(str(settings.get("precision", "auto")), device)
    own = {name: metrics.clone() for name in datamodules}
    metrics.to(device)
    sources, seen, start = {}, 0, time.perf_counter()
    for name, dm in datamodules.items():
        if len(dm.datasets[split]) == 0:
            sources[name] = {"samples": 0, "shard_dir": str(dm.shard_dir), "note": f"no samples in its {split} split"}
            log.info("%s: no samples in its %s split (%s)", name, split, dm.shard_dir)
            continue
        mine, n, t0 = own[name].to(device), 0, time.perf_counter()
        report = settings.get("report") or {}
        records = SampleRecords(_min_prob(metrics), 0.1, None, name) if report.get("samples", False) else None
        for batch, pred in forward_batches(model, dm.loader(split, training=False), device, precision,
                                           bool(settings.get("channels_last", True)),
                                           bool(settings.get("progress", True)), desc=f"evaluate {name}",
                                           fold_batch_norm=bool(settings.get("fold_batch_norm", True))):
            inputs = M.inputs(pred, batch)
            mine.update(**inputs)
            metrics.update(**inputs)
            if records is not None:
                records.update(batch, pred)
            n += len(batch["state"])
        res = _record(mine, n, time.perf_counter() - t0, str(dm.shard_dir), _dataset(dm, split), split,
                      {**info, "source": name}, device, precision, extra)
        if records is not None and len(records):
            res["records"] = write_records(records, dm.datasets[split], dm.manifest["config"]["raster"],
                                           Path(out_dir) / "sources" / name, int(report.get("pictures_per_slice", 3)))
        write_outputs(Path(out_dir) / "sources" / name, res)
        sources[name] = {"samples": n, "metrics": res["metrics"], "shard_dir": res["shard_dir"],
                         "dataset": res["dataset"]}
        seen += n
        log.info("%s %s %s: %s", info.get("label"), name, split, res["metrics"])
    if not seen:
        raise ValueError(f"the {split} splits of every source ({', '.join(datamodules)}) have no samples")
    pool = {"name": "+".join(datamodules), "sources": list(datamodules),
            "split_samples": sum(len(dm.datasets[split]) for dm in datamodules.values())}
    out = _record(metrics, seen, time.perf_counter() - start, {n: s["shard_dir"] for n, s in sources.items()}, pool,
                  split, info, device, precision, {"sources": sources, **extra})
    write_outputs(Path(out_dir), out)
    log.info("%s %s (all sources): %s", info.get("label"), split, out["metrics"])
    return out


def write_outputs(run_dir: Path, out: dict) -> None:
    """``metrics.json``, ``tables.md`` and ``calibration.png`` of one evaluation."""
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run_dir / "metrics.json", out)
    label = out["model"]["label"]
    difficulty = difficulty_table([(label, out)])
    far, title = far_horizon([(label, out)])
    sources = "".join(f"- {name}: {s['samples']} samples, @1s {_num(s['metrics'].get('at_1s'))}, {title} "
                      f"{_num(s['metrics'].get(far))} (sources/{name}/tables.md)\n" if s.get("samples") else
                      f"- {name}: {s['note']}\n" for name, s in (out.get("sources") or {}).items())
    atomic_write_text(run_dir / "tables.md", f"# {label} — {out['dataset']['name']} {out['split']} "
                      f"({out['samples']} samples)\n\n" + (f"## Sources\n\n{sources}\n" if sources else "") +
                      f"## Table I\n\n{table1([(label, out)])}\n\n"
                      f"## Table II (displacement {title} per maneuver)\n\n{table2([(label, out)])}\n" +
                      (f"\n## INTERPRET (INTERACTION's benchmark metrics)\n\n{interpret_table([(label, out)])}\n"
                       if interpret_table([(label, out)]) else "") +
                      (f"\n## Difficulty slices (FDE of the selected mode / of constant velocity, by CV's final "
                       f"error)\n\n{difficulty}\n" if difficulty else ""))
    plot_calibration(run_dir / "calibration.png", [(label, out)])


def _num(x) -> str:
    return "—" if x is None else f"{x:.2f}"
