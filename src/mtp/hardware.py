"""What the machine computes fast: the CPU (model, flags), native bf16, and ``precision: auto``.

bf16 is fast only where the hardware computes it: CUDA GPUs with bf16 (Ampere and newer), and CPUs
with AVX-512 BF16 or AMX (Intel Cooper Lake, Sapphire Rapids and newer; AMD Zen 4 and newer). On
any other CPU PyTorch emulates it, and a bf16 training run is several times *slower* than fp32
(measured in docs/BENCHMARKS.md: 14x on an AVX2-only AMD EPYC, 1.2-1.5x on an AVX-512 Xeon without BF16).
So ``auto`` — the default of the
training presets (``trainer.precision``), of evaluation and of :class:`mtp.run.predict.Predictor`
(``evaluation.precision``) — means bf16 where it is native and fp32 everywhere else, and an explicit
bf16 request where it is not native logs one warning line with the expected slowdown.

Detection: torch's own CPU feature probes (``torch.cpu._is_avx512_bf16_supported``,
``torch.cpu._is_amx_tile_supported``, the ones its compiler uses), else the ``flags`` of
``/proc/cpuinfo``. ``MTP_CPU_BF16=1`` / ``0`` overrides the answer (a CPU the probes misread; tests).
"""
from __future__ import annotations

import functools
import logging
import os
import platform
from typing import TYPE_CHECKING

if TYPE_CHECKING:          # annotations only: the functions import torch themselves
    import torch


log = logging.getLogger(__name__)

BF16_FLAGS = ("avx512_bf16", "amx_bf16")               # /proc/cpuinfo names of native bf16 arithmetic
SHOWN_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")
TRAINER_PRECISIONS = ("auto", "32-true", "32", "16-mixed", "16", "bf16-mixed", "bf16", "bf16-true", "64-true", "64",
                      "16-true", "transformer-engine")
EVAL_PRECISIONS = ("auto", "32", "bf16")
# docs/BENCHMARKS.md ("Precision and the CPU"): bf16-mixed against 32-true, python benchmarks/train_throughput.py
# experiment=cpu_small, on CPUs without native bf16 (with AVX-512 the emulation costs less than with AVX2 only).
EMULATED_SLOWDOWN = {"avx512f": "1.2-1.5x slower, measured on an AVX-512 Xeon (Skylake) without BF16",
                     "avx2": "about 14x slower, measured on an AVX2-only AMD EPYC"}


@functools.lru_cache(maxsize=1)
def cpu_info() -> dict:
    """``{"model": str, "flags": [the SHOWN_FLAGS it has], "bf16_native": bool}`` of this machine."""
    model, flags = None, set()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and model is None:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = set(value.split())
    except OSError:
        pass
    model = model or platform.processor() or platform.machine()
    return {"model": model, "flags": [f for f in SHOWN_FLAGS if f in flags], "bf16_native": _cpu_bf16(flags)}


def _cpu_bf16(flags: set) -> bool:
    import torch

    probes = [getattr(torch.cpu, name, None) for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")]
    if all(callable(p) for p in probes):
        try:
            return any(bool(p()) for p in probes)
        except RuntimeError:
            pass
    return any(f in flags for f in BF16_FLAGS)


def cpu_bf16_native() -> bool:
    """Whether this CPU computes bf16 natively (AVX-512 BF16 or AMX); ``MTP_CPU_BF16`` overrides."""
    if os.environ.get("MTP_CPU_BF16") in ("0", "1"):
        return os.environ["MTP_CPU_BF16"] == "1"
    return cpu_info()["bf16_native"]


def bf16_native(device_type: str) -> bool:
    """Whether ``device_type`` (``cpu`` / ``cuda``) computes bf16 natively."""
    import torch

    if device_type == "cuda":
        if not torch.cuda.is_available():
            return False
        try:
            return bool(torch.cuda.is_bf16_supported(including_emulation=False))
        except TypeError:   # older torch: no emulation argument
            return bool(torch.cuda.is_bf16_supported())
    if device_type == "cpu":
        return cpu_bf16_native()
    return False


def describe_cpu() -> str:
    """One line: the CPU model, its vector flags, and whether bf16 is native."""
    info = cpu_info()
    return (f"{info['model']} ({', '.join(info['flags']) or 'no AVX2'}; bf16 "
            f"{'native' if cpu_bf16_native() else 'emulated'})")


_WARNED: set = set()


def _warn_emulated(setting: str, value: str) -> None:
    """One warning line per setting and process."""
    if (setting, value) in _WARNED:
        return
    _WARNED.add((setting, value))
    slowdown = EMULATED_SLOWDOWN["avx512f" if "avx512f" in cpu_info()["flags"] else "avx2"]
    log.warning("%s=%s on a CPU without native bf16 (%s): bf16 is emulated there and expected to run slower than "
                "fp32 (%s); %s=auto picks fp32 on this CPU", setting, value, describe_cpu(), slowdown, setting)


def accelerator_type(accelerator: str) -> str:
    """``cuda`` or ``cpu`` for a Lightning ``trainer.accelerator`` (``auto``: CUDA when there is one)."""
    import torch

    accelerator = str(accelerator)
    if accelerator in ("gpu", "cuda"):
        return "cuda"
    if accelerator == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    return "cpu" if accelerator == "cpu" else accelerator


def trainer_precision(precision, accelerator="auto", probe=None) -> str:
    """Lightning's ``precision`` for ``trainer.precision``: ``auto`` is ``bf16-mixed`` where the
    accelerator computes bf16 natively, else ``32-true`` — on a CPU with native bf16, what ``probe()``
    answers where one is given (the faster of the two for the run's model, measured:
    :func:`mtp.run.precision.measured_cpu_precision`); other values pass through (a bf16 one on a CPU
    without native bf16 with a warning)."""
    precision = str(precision)
    if precision not in TRAINER_PRECISIONS:
        raise ValueError(f"trainer.precision must be one of {', '.join(TRAINER_PRECISIONS)}, got '{precision}'")
    device = accelerator_type(accelerator)
    if precision == "auto":
        if not bf16_native(device):
            return "32-true"
        return probe() if probe is not None and device == "cpu" else "bf16-mixed"
    if precision.startswith("bf16") and device == "cpu" and not cpu_bf16_native():
        _warn_emulated("trainer.precision", precision)
    return precision


def eval_precision(precision, device: torch.device | str) -> str:
    """``32`` or ``bf16`` for ``evaluation.precision`` on ``device``: ``auto`` is bf16 where it is
    native (the backbone under autocast, the head in fp32), else 32; an explicit bf16 on a CPU
    without native bf16 is kept, with a warning."""
    import torch

    precision = str(precision)
    if precision not in EVAL_PRECISIONS:
        raise ValueError(f"evaluation.precision must be auto, 32 or bf16, got '{precision}'")
    device_type = torch.device(device).type
    if precision == "auto":
        return "bf16" if bf16_native(device_type) else "32"
    if precision == "bf16" and device_type == "cpu" and not cpu_bf16_native():
        _warn_emulated("evaluation.precision", precision)
    return precision


#: ``evaluation.batch_size: auto`` per device type. On a CPU the forward pass is memory-bound: batch 32 ran 2.6x the
#: samples/s of batch 256 (MobileNet-v2 x0.5 at 128 px, 2 cores, docs/BENCHMARKS.md "Evaluation"); a GPU wants more.
EVAL_BATCH = {"cpu": 32, "cuda": 256}


def eval_batch_size(setting, device: torch.device | str) -> int:
    """``evaluation.batch_size`` on ``device``: ``auto`` is :data:`EVAL_BATCH`'s (256 elsewhere); a number >= 1 is
    itself. A device named by a string is read without importing torch (the config checks run before it)."""
    device_type = device.split(":")[0] if isinstance(device, str) else device.type
    if str(setting) == "auto":
        return EVAL_BATCH.get(device_type, 256)
    if isinstance(setting, bool) or not isinstance(setting, int) or setting < 1:
        raise ValueError(f"evaluation.batch_size must be auto or a number of samples >= 1, got {setting!r}")
    return setting


def hardware_record(device_type: str, precision: str) -> dict:
    """What a run records of the machine beside its numbers (``metrics.json``, ``train_metrics.json``)."""
    import torch

    out = {"device": device_type, "precision": precision, "cpu": cpu_info()["model"], "cpu_flags": cpu_info()["flags"],
           "cpu_bf16_native": cpu_bf16_native(), "threads": torch.get_num_threads(),
           "torch": torch.__version__}
    if device_type == "cuda" and torch.cuda.is_available():
        out["gpu"] = torch.cuda.get_device_name()
    return out
