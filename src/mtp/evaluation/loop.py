"""One evaluation: a predictor over one split, its metrics, and the files of a run directory.

:func:`evaluate_model` is the one evaluation routine (``eval.py`` and test-after-fit both end
here): batched forward passes over a DataModule split, every metric of a
:class:`torchmetrics.MetricCollection` updated per batch, and ``metrics.json``, ``tables.md`` (the
paper's Table I and II layouts) and ``calibration.png`` written into the run directory.

A predictor is any ``nn.Module`` whose ``forward(raster, state, *extra)`` returns ``traj``
(B, M, H, 2) and ``logits`` (B, M) (optionally ``mode_valid`` (B, M)); ``extra_inputs`` names the
batch fields it takes besides raster and state, and an ``evaluation_notes()`` method may add
entries to ``metrics.json``.
"""
from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import torch
from torchmetrics import MetricCollection
from tqdm import tqdm

from mtp import metrics as M
from mtp.data.store import atomic_write_json, atomic_write_text
from mtp.evaluation.plots import plot_calibration
from mtp.evaluation.tables import table1, table2
from mtp.hardware import eval_precision, hardware_record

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
                    channels_last: bool = True, progress: bool = True, desc: str = "evaluate"):
    """Yield ``(batch, prediction)`` for every batch of ``loader``, the batch on ``device``.

    ``precision``: ``auto`` (bf16 where ``device`` computes it natively, else 32:
    :func:`mtp.hardware.eval_precision`), ``32`` or ``bf16`` (the backbone under bf16 autocast; the
    head stays fp32). ``channels_last``: memory layout of every submodule that has
    ``set_channels_last`` (the same model; faster on CPU)."""
    model.eval().to(device)
    if channels_last:
        for m in model.modules():
            if hasattr(m, "set_channels_last"):
                m.set_channels_last(True)
    precision = eval_precision(precision, device)
    autocast = (torch.autocast(device.type, dtype=torch.bfloat16) if precision == "bf16"
                else contextlib.nullcontext())
    extra = getattr(model, "extra_inputs", ())
    with torch.inference_mode():
        for batch in tqdm(loader, desc=desc, unit="batch", disable=not progress, dynamic_ncols=True):
            batch = _to(batch, device)
            with autocast:
                pred = model(batch["raster"], batch["state"], *(batch[k] for k in extra))
            yield batch, pred


def run_inference(model: torch.nn.Module, loader, metrics: MetricCollection, device: torch.device,
                  precision: str = "auto", channels_last: bool = True, progress: bool = True) -> int:
    """Batched forward passes over ``loader`` (:func:`forward_batches`), updating ``metrics``;
    returns the number of samples."""
    metrics.to(device)
    seen = 0
    for batch, pred in forward_batches(model, loader, device, precision, channels_last, progress):
        metrics.update(**M.inputs(pred, batch))
        seen += len(batch["state"])
    return seen


def evaluate_model(model: torch.nn.Module, datamodule, metrics: MetricCollection, settings: dict,
                   out_dir: Path, split: str = "test", info: dict | None = None) -> dict:
    """Evaluate ``model`` on ``split`` of a set-up ``datamodule`` and write ``metrics.json``,
    ``tables.md`` and ``calibration.png`` into ``out_dir``; returns what ``metrics.json`` holds.

    ``settings``: ``accelerator``, ``precision``, ``channels_last``, ``progress`` (see
    :func:`run_inference`). ``info``: what is evaluated — at least ``label`` (the row name) and
    ``modes`` — stored as ``metrics.json["model"]`` with anything else the caller adds (``config``,
    ``checkpoint``, …) at the top level."""
    info = dict(info or {})
    extra = {k: info.pop(k) for k in ("config", "checkpoint") if k in info}
    ds = datamodule.datasets[split]
    if len(ds) == 0:
        raise ValueError(f"{datamodule.shard_dir}: the {split} split has no samples")
    device = device_for(str(settings.get("accelerator", "auto")))
    precision = eval_precision(str(settings.get("precision", "auto")), device)
    start = time.perf_counter()
    seen = run_inference(model, datamodule.loader(split, training=False), metrics, device, precision,
                         bool(settings.get("channels_last", True)), bool(settings.get("progress", True)))
    seconds = time.perf_counter() - start
    results = M.compute(metrics)
    manifest = datamodule.manifest
    out = {"metrics": M.summary(metrics, results), "results": results, "model": info, "split": split,
           "samples": seen, "shard_dir": str(datamodule.shard_dir),
           "dataset": {"name": manifest["config"]["name"], "config_hash": manifest["config_hash"],
                       "source": manifest["config"]["source"], "split_samples": len(ds)},
           "seconds": round(seconds, 2), "samples_per_second": round(seen / max(seconds, 1e-9), 1),
           "hardware": hardware_record(device.type, precision), **extra}
    if hasattr(model, "evaluation_notes"):
        out.update(model.evaluation_notes())
    write_outputs(Path(out_dir), out)
    log.info("%s %s: %s", info.get("label"), split, out["metrics"])
    return out


def write_outputs(run_dir: Path, out: dict) -> None:
    """``metrics.json``, ``tables.md`` and ``calibration.png`` of one evaluation."""
    run_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_json(run_dir / "metrics.json", out)
    label = out["model"]["label"]
    atomic_write_text(run_dir / "tables.md", f"# {label} — {out['dataset']['name']} {out['split']} "
                      f"({out['samples']} samples)\n\n## Table I\n\n{table1([(label, out)])}\n\n"
                      f"## Table II (displacement @6s per maneuver)\n\n{table2([(label, out)])}\n")
    plot_calibration(run_dir / "calibration.png", [(label, out)])
