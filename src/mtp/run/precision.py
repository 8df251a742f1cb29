"""``trainer.precision: auto`` on a CPU with native bf16: the faster of fp32 and bf16, measured.

Native bf16 arithmetic does not make every model faster in bf16: before the strided depthwise
convolutions ran in fp32 (:data:`mtp.models.backbones.FP32_STRIDED_DEPTHWISE_ON_CPU`), the CPU preset
trained 0.89x as fast in bf16-mixed as in fp32 on an AMD EPYC with AVX-512 BF16, and flags alone picked
bf16 (docs/BENCHMARKS.md, "Training step"). So where bf16 is native, ``auto`` times a few training steps of
the run's own model (its backbone, raster size, memory layout, optimizer and batch size, on random
rasters) in each precision, alternated, and takes the faster; fp32 where they are within 3 %. The
answer is cached per CPU model, core count, torch version and model (``$MTP_CACHE_DIR/cpu_precision.json``,
else ``$XDG_CACHE_HOME/mtp/``, default ``~/.cache/mtp/``), so it is measured once (about 3 s) and every
later run reads it. Where bf16 is emulated fp32 is taken without measuring (bf16 is several times slower
there: :mod:`mtp.hardware`).

``MTP_CPU_PRECISION=32-true|bf16-mixed`` answers without measuring (tests; a machine you know). A run of
several processes (``trainer.devices`` or ``num_nodes`` > 1, torchrun) does not measure: its ranks must
agree, so they take the flags' answer (bf16 where native).
Nothing of the measurement reaches the run: the random generators are restored after it.
"""
from __future__ import annotations

import hashlib
import json
import logging
import os
import statistics
import time
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from mtp.hardware import cpu_info

log = logging.getLogger(__name__)

ENV = "MTP_CPU_PRECISION"
CHOICES = ("32-true", "bf16-mixed")
MARGIN = 1.03          # bf16 must be this much faster to be chosen (within noise fp32 is the safer)


def cache_file() -> Path:
    """``$MTP_CACHE_DIR/cpu_precision.json``, else ``$XDG_CACHE_HOME/mtp/…``, else ``~/.cache/mtp/…``."""
    if os.environ.get("MTP_CACHE_DIR"):
        return Path(os.environ["MTP_CACHE_DIR"]) / "cpu_precision.json"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mtp" / "cpu_precision.json"


def _key(cfg: DictConfig) -> str:
    """What decides the answer: the machine, torch, and the model's shape of work."""
    model = OmegaConf.to_container(cfg.model, resolve=True)
    what = {"cpu": cpu_info()["model"], "flags": cpu_info()["flags"], "cores": os.cpu_count(),
            "threads": torch.get_num_threads(), "torch": torch.__version__,
            "backbone": model.get("backbone"), "raster": [int(cfg.raster.channels), int(cfg.raster.size)],
            "channels_last": bool(model.get("channels_last")), "inputs": model.get("inputs"),
            "optimizer": model.get("optimizer"), "batch": int(cfg.data.loader.batch_size), "modes": cfg.get("modes")}
    return hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]


def measured_cpu_precision(cfg: DictConfig, build_model, steps: int = 4, repeats: int = 3) -> str:
    """``32-true`` or ``bf16-mixed``, whichever trains ``cfg``'s model (``build_model(cfg)``) faster on
    this CPU (cached; see the module docstring)."""
    if os.environ.get(ENV) in CHOICES:
        return os.environ[ENV]
    path, key = cache_file(), _key(cfg)
    try:
        cached = json.loads(path.read_text())
    except (OSError, ValueError):
        cached = {}
    if isinstance(cached, dict) and isinstance(cached.get(key), dict) and cached[key].get("choice") in CHOICES:
        return cached[key]["choice"]
    rates = _measure(cfg, build_model, steps, repeats)
    choice = "bf16-mixed" if rates["bf16-mixed"] > MARGIN * rates["32-true"] else "32-true"
    log.info("trainer.precision=auto: %s on this CPU (%s), measured on the run's model: fp32 %.0f, bf16-mixed %.0f "
             "samples/s; cached in %s (%s=32-true|bf16-mixed to set it)", choice, cpu_info()["model"],
             rates["32-true"], rates["bf16-mixed"], path, ENV)
    entry = {"choice": choice, "samples_per_s": {k: round(v, 1) for k, v in rates.items()},
             "cpu": cpu_info()["model"], "torch": torch.__version__, "measured": time.strftime("%Y-%m-%d")}
    try:
        from mtp.data.store import atomic_write_json

        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, {**(cached if isinstance(cached, dict) else {}), key: entry})
    except OSError as e:              # a read-only home: measured again next time, said once
        log.warning("trainer.precision=auto: cannot cache the measurement in %s (%s)", path, e)
    return choice


def _measure(cfg: DictConfig, build_model, steps: int, repeats: int) -> dict[str, float]:
    """Samples/s of the run's model in each precision: ``repeats`` alternated timings of ``steps``
    training steps (after one warm-up step each) on random inputs; the median."""
    B, C, S = int(cfg.data.loader.batch_size), int(cfg.raster.channels), int(cfg.raster.size)
    H, P = int(cfg.horizon), int(cfg.data.samples.history_steps)
    rates: dict[str, list[float]] = {c: [] for c in CHOICES}
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        model = build_model(cfg)
        model.train()
        opt = model.optimizer_factory(model.parameters())   # the optimizer alone: a run-length schedule needs a trainer
        batch = {"raster": torch.randint(0, 256, (B, C, S, S), dtype=torch.uint8), "state": torch.rand(B, 3) * 10,
                 "future": torch.cumsum(torch.rand(B, H, 2), 1), "future_valid": torch.ones(B, H, dtype=torch.bool),
                 "history": torch.zeros(B, P, 2), "history_valid": torch.ones(B, P, dtype=torch.bool)}
        args = [batch[k] for k in ("raster", "state", *model.extra_inputs)]

        def step(bf16: bool) -> None:
            with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                out = model.loss(model(*args), batch["future"], batch["future_valid"])
            opt.zero_grad(set_to_none=True)
            out["loss"].backward()
            opt.step()

        for _ in range(repeats):
            for choice in CHOICES:
                step(choice != "32-true")
                start = time.perf_counter()
                for _ in range(steps):
                    step(choice != "32-true")
                rates[choice].append(B * steps / (time.perf_counter() - start))
    return {k: statistics.median(v) for k, v in rates.items()}
