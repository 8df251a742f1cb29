"""Ship a trained model: TorchScript or ONNX, any batch size, probabilities out.

``export(cfg)`` (``src/export.py``) wraps the checkpoint's backbone and head in
:class:`mtp.models.module.ExportedPredictor` — ``(raster uint8 (B, C, S, S), state float32 (B, 3))
-> (traj (B, M, H, 2) actor frame at t in metres, probs (B, M))``, the softmax taken once, inside —
and writes it with a dynamic batch dimension, plus ``<out>.json`` saying what the inputs must be
(the raster config that renders them, the state's order and units) and what comes out. When the
runtime is there (TorchScript always, ONNX Runtime with ``pip install -e '.[export]'``) the written
file is loaded back and checked against the eager model on a batch of another size.
"""
from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import torch
from omegaconf import DictConfig

from mtp.data.samples import STATE_NAMES
from mtp.data.store import atomic_write_text, refuse_to_replace
from mtp.models.module import HISTORY_INPUTS, ExportedPredictor, TrajectoryPredictor
from mtp.run.builders import load_model, set_mode_temperature
from mtp.run.configs import dataset_spec, plain

log = logging.getLogger(__name__)
FORMATS = ("onnx", "torchscript")


def example_inputs(raster_cfg, batch: int, seed: int = 0, history_steps: int | None = None) -> tuple[torch.Tensor, ...]:
    """(raster, state) of ``batch`` random samples, plus (history, history_valid) of ``history_steps``
    past positions near the constant-velocity line (a few unobserved) when that is given."""
    g = torch.Generator().manual_seed(seed)
    raster = torch.randint(0, 256, (batch, raster_cfg.channels, raster_cfg.size, raster_cfg.size), dtype=torch.uint8,
                           generator=g)
    state = torch.rand(batch, 3, generator=g) * torch.tensor([15.0, 2.0, 0.3])
    if not history_steps:
        return raster, state
    back = torch.arange(history_steps, 0, -1, dtype=torch.float32) * 0.1
    history = torch.stack([-state[:, :1] * back, torch.zeros(batch, history_steps)], -1)
    history = history + 0.2 * torch.randn(history.shape, generator=g)
    valid = torch.rand(batch, history_steps, generator=g) > 0.2
    return raster, state, history, valid


def _history_steps(model: TrajectoryPredictor) -> int | None:
    return int(model.hparams.get("history_steps", 10)) if model.extra_inputs else None


def write(model: TrajectoryPredictor, raster_cfg, fmt: str, out: Path) -> ExportedPredictor:
    """Write ``model`` as ``fmt`` to ``out`` (a temp file renamed into place); returns the wrapper."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {', '.join(FORMATS)}, got '{fmt}'")
    wrapper = ExportedPredictor(model).eval()
    args = example_inputs(raster_cfg, 2, history_steps=_history_steps(model))
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    try:
        with torch.no_grad():
            if fmt == "torchscript":
                torch.jit.trace(wrapper, args).save(str(tmp))
            else:
                try:
                    import onnxscript  # noqa: F401  (torch's ONNX exporter needs it)
                except ImportError as e:
                    raise ImportError("format=onnx needs onnx and onnxscript: pip install -e '.[export]'") from e
                batch = torch.export.Dim("batch")
                torch.onnx.export(wrapper, args, str(tmp), input_names=["raster", "state", *wrapper.extra_inputs],
                                  output_names=["traj", "probs"], dynamic_shapes=tuple({0: batch} for _ in args),
                                  dynamo=True, verbose=False)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return wrapper


def run_exported(path: Path, fmt: str, raster: torch.Tensor, state: torch.Tensor, *extra: torch.Tensor):
    """(traj, probs) of an exported file, as numpy arrays; ``extra``: (history, history_valid) for a
    model that takes them."""
    if fmt == "torchscript":
        module = torch.jit.load(str(path))
        with torch.no_grad():
            traj, probs = module(raster, state, *extra)
        return traj.numpy(), probs.numpy()
    import onnxruntime as ort

    runner = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = ("raster", "state", *HISTORY_INPUTS)[:2 + len(extra)]
    traj, probs = runner.run(None, {n: x.numpy() for n, x in zip(names, (raster, state, *extra))})
    return traj, probs


def export(cfg: DictConfig) -> dict:
    """``src/export.py``: ``ckpt_path`` as ``format`` into ``out`` (+ ``<out>.json``)."""
    out = Path(cfg.out)
    refuse_to_replace([out, out.with_name(out.name + ".json")], bool(cfg.overwrite), "out")
    out.parent.mkdir(parents=True, exist_ok=True)
    model, saved = load_model(cfg.ckpt_path, cfg.get("trusted_targets") or ())
    if not isinstance(model, TrajectoryPredictor):
        raise ValueError(f"ckpt_path: {cfg.ckpt_path} holds no TrajectoryPredictor")
    set_mode_temperature(model, cfg.get("mode_temperature"))
    raster_cfg = dataset_spec(saved).raster
    wrapper = write(model, raster_cfg, str(cfg.format), out)
    info = {"format": str(cfg.format), "checkpoint": str(Path(cfg.ckpt_path).resolve()), "label": saved.get("label"),
            "inputs": {"raster": {"dtype": "uint8", "shape": ["batch", raster_cfg.channels, raster_cfg.size,
                                                              raster_cfg.size],
                                  "rendered_with": plain(saved.raster), "frame": "actor at t, heading up"},
                       "state": {"dtype": "float32", "shape": ["batch", 3], "order": list(STATE_NAMES),
                                 "units": ["m/s", "m/s^2", "rad/s"]}},
            "outputs": {"traj": {"shape": ["batch", int(saved.modes), int(saved.horizon), 2],
                                 "frame": "actor at t (origin at the box centre, +x forward, +y left), metres",
                                 "dt_s": 0.1},
                        "probs": {"shape": ["batch", int(saved.modes)], "note": "softmax applied; rows sum to 1",
                                  "mode_temperature": model.mode_temperature}}}
    if model.extra_inputs:
        P = _history_steps(model)
        info["inputs"].update({"history": {"dtype": "float32", "shape": ["batch", P, 2],
                                           "frame": "actor at t, metres; history[:, p] at t - (P - p) * 0.1 s",
                                           "from": "the samples' history (mtp.data.samples)"},
                               "history_valid": {"dtype": "bool", "shape": ["batch", P]}})
    inputs = example_inputs(raster_cfg, 3, seed=1, history_steps=_history_steps(model))   # another batch size
    try:
        traj, probs = run_exported(out, str(cfg.format), *inputs)
    except ImportError:
        info["check"] = "not run: onnxruntime is not installed (pip install -e '.[export]')"
    else:
        with torch.no_grad():
            ref_traj, ref_probs = wrapper(*inputs)
        err = float(max(abs(traj - ref_traj.numpy()).max(), abs(probs - ref_probs.numpy()).max()))
        info["check"] = {"batch": 3, "max_abs_error_vs_eager": err}
        if err > 1e-4:
            raise ValueError(f"{out}: the exported model differs from the eager one by {err:.3g} (> 1e-4)")
    atomic_write_text(out.with_name(out.name + ".json"), json.dumps(info, indent=1))
    log.info("exported %s to %s (%s)", cfg.ckpt_path, out, info["check"])
    return info
