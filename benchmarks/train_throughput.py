"""Training-step samples/s: on precomputed shards vs in memory, where the time of a step goes, and what each
speed lever gives, side by side in one run.

    python benchmarks/train_throughput.py [--steps 40] [--warmup 5] [train.yaml overrides ...]
    python benchmarks/train_throughput.py --profile [--before] [--steps 10] experiment=interaction data.root=<dir>
    python benchmarks/train_throughput.py --levers [--repeats 3] experiment=interaction data.root=<dir>
    python benchmarks/train_throughput.py --processes 2 [--repeats 3] experiment=interaction data.root=<dir>

Default: ``trainer.precision=auto`` (the presets' default) resolved as training resolves it
(:func:`mtp.hardware.trainer_precision`); both runs use the full Lightning loop (no validation, no logging
or checkpoints), the same model config and batch size. The in-memory run cycles through batches taken from
the same shards beforehand, so it measures the model alone; the ratio shards / in-memory says whether the
input pipeline starves the model (1.0 = never).

``--profile``: torch.profiler over ``--steps`` training steps on in-memory batches (forward, loss,
backward, Adam step: a plain loop, Lightning's per-step work measured apart), its operators' own time by
kind — 1×1 convolutions, depthwise convolutions (strided and not), the stem, batch norm, activations,
dtype casts, the head's matrix products, the optimizer, everything else — forward and backward apart;
the step's FLOPs (three times the forward's, counted by ``torch.utils.flop_counter``) and the GFLOP/s it
reaches against this machine's fp32
and bf16 GEMM rates measured in the same run; and what Lightning's loop adds per step.

``--levers``: each lever against the configuration as it was before the levers (in-place ReLU6, strided
depthwise convolutions under autocast, Adam's for-loop) and all of them together, in fp32 and (where the CPU computes
bf16 natively, or on a GPU) in bf16,
in memory, alternated and repeated ``--repeats`` times (the median is printed): a ratio measured side by
side on one machine.
"""
import argparse
import contextlib
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import lightning as L  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from torch import nn  # noqa: E402
from torch.utils.data import DataLoader  # noqa: E402

from mtp.hardware import cpu_bf16_native, describe_cpu, trainer_precision  # noqa: E402
from mtp.models import backbones  # noqa: E402
from mtp.run.builders import build_datamodule, build_model, ensure_dataset  # noqa: E402


class Timer(L.Callback):
    def __init__(self, warmup: int):
        self.warmup, self.start, self.samples = warmup, None, 0

    def on_train_batch_start(self, trainer, module, batch, batch_idx):
        if trainer.global_step == self.warmup:
            self.start = time.perf_counter()

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        if self.start is not None:
            self.samples += len(batch["state"])

    def rate(self) -> float:
        return self.samples / (time.perf_counter() - self.start)


class InMemory(L.LightningDataModule):
    def __init__(self, batches):
        super().__init__()
        self.batches = batches

    def train_dataloader(self):
        return DataLoader(self.batches, batch_size=None, shuffle=False)


def fit(cfg, datamodule, steps, warmup, precision: str | None = None, old_relu6: bool = False) -> float:
    torch.manual_seed(0)
    model = build_model(cfg)
    if old_relu6:
        for m in model.modules():
            if isinstance(m, nn.ReLU6):
                m.inplace = True
    timer = Timer(warmup)
    precision = precision or trainer_precision(cfg.trainer.precision, cfg.trainer.accelerator)
    trainer = L.Trainer(accelerator=cfg.trainer.accelerator, devices=1, precision=precision,
                        max_steps=warmup + steps, limit_val_batches=0, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[timer],
                        use_distributed_sampler=False)
    trainer.fit(model, datamodule)
    return timer.rate()


def load(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train", [*overrides, "paths.run_dir=outputs/benchmarks/train_throughput"])
    return cfg


def cached_batches(cfg, n: int = 8):
    dm = build_datamodule(cfg, ensure_dataset(cfg))
    dm.setup()
    out = []
    for batch in dm.loader("train"):
        out.append(batch)
        if len(out) == n:
            break
    return dm, out


def gemm_rate(dtype, n: int = 1024, repeats: int = 30) -> float:
    x, y = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    for _ in range(3):
        x @ y
    start = time.perf_counter()
    for _ in range(repeats):
        x @ y
    return 2 * n ** 3 * repeats / (time.perf_counter() - start) / 1e9


# --- --profile ------------------------------------------------------------------------------------

def _kind(name: str, shapes) -> str | None:
    """The kind of an operator of a MobileNet training step, from its name and input shapes."""
    if name in ("aten::convolution_backward", "aten::mkldnn_convolution", "aten::thnn_conv2d",
                "aten::_slow_conv2d_forward", "aten::_slow_conv2d_backward"):
        back = name.endswith("backward")
        w = shapes[2] if back else shapes[1]
        x, y = (shapes[1], shapes[0]) if back else (shapes[0], None)
        if len(w) != 4:
            return "convolution (other)"
        if w[1] == 1 and w[2] > 1:      # the backward's input and output shapes show the stride
            strided = y is not None and len(y) == 4 and len(x) == 4 and y[-1] < x[-1]
            what = "depthwise 3x3, strided," if strided else "depthwise 3x3"
        elif w[2] == 1:
            what = "1x1 convolution"
        else:
            what = "stem convolution"
        return f"{what} {'backward' if back else 'forward'}"
    if "batch_norm" in name:
        return f"batch norm {'backward' if 'backward' in name else 'forward'}"
    if name in ("aten::hardtanh_backward", "aten::threshold_backward"):
        return "ReLU6 / ReLU backward"
    if name in ("aten::hardtanh", "aten::hardtanh_", "aten::clamp", "aten::clamp_", "aten::relu", "aten::relu_"):
        return "ReLU6 / ReLU forward"
    if name in ("aten::copy_", "aten::_to_copy", "aten::clone"):
        return "dtype / layout copies"
    if name in ("aten::addmm", "aten::mm", "aten::bmm", "aten::linear"):
        return "head matrix products"
    if "adam" in name.lower() or name.startswith("aten::_foreach") or name in ("aten::lerp_", "aten::addcdiv_",
                                                                                 "aten::addcmul_", "aten::sqrt"):
        return "optimizer"
    return None


def profile(overrides, batches, steps: int, bf16: bool, before: bool = False) -> None:
    from torch.profiler import ProfilerActivity
    from torch.profiler import profile as torch_profile
    from torch.utils.flop_counter import FlopCounterMode

    torch.manual_seed(0)
    # before: the step as it was before the levers (in-place ReLU6, strided depthwise under autocast, Adam's for-loop)
    cfg = load([*overrides, *(["model.optimizer.fused=false"] if before else [])])
    backbones.FP32_STRIDED_DEPTHWISE_ON_CPU = not before
    model = build_model(cfg)
    for m in model.modules() if before else ():
        if isinstance(m, nn.ReLU6):
            m.inplace = True
    model.train()
    opt = model.optimizer_factory(model.parameters())   # the optimizer alone: a run-length schedule needs a trainer

    def step(b):
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = model.loss(model(b["raster"], b["state"]), b["future"], b["future_valid"])
        opt.zero_grad(set_to_none=True)
        out["loss"].backward()
        opt.step()

    for i in range(5):
        step(batches[i % len(batches)])
    start = time.perf_counter()
    for i in range(steps):
        step(batches[i % len(batches)])
    wall = (time.perf_counter() - start) / steps
    # FLOPs: the forward's, counted, times 3 for forward + backward (torch's counter takes a grouped
    # convolution's backward for a dense one: 18x the forward for MobileNet-v2 instead of about 2x)
    with FlopCounterMode(display=False) as flops, torch.no_grad():
        model(batches[0]["raster"], batches[0]["state"])
    gflop = 3 * flops.get_total_flops() / 1e9
    with torch_profile(activities=[ProfilerActivity.CPU], record_shapes=True) as prof:
        for i in range(steps):
            step(batches[i % len(batches)])
    kinds: dict[str, float] = {}
    total = 0.0
    for e in prof.key_averages(group_by_input_shape=True):
        if e.key.startswith(("autograd::", "Optimizer.", "ProfilerStep")) or "Backward" in e.key:
            continue
        ms = e.self_cpu_time_total / 1000 / steps
        total += ms
        kind = _kind(e.key, e.input_shapes) or ("optimizer" if e.key.startswith("aten::_fused_adam")
                                                else "other operators")
        kinds[kind] = kinds.get(kind, 0.0) + ms
    b = len(batches[0]["state"])
    fp32, bf16_rate = gemm_rate(torch.float32), gemm_rate(torch.bfloat16)
    print(f"\nprofile{' (before the levers)' if before else ''}: {'bf16-mixed' if bf16 else '32-true'}, batch {b}, "
          f"{steps} steps; {wall * 1000:.1f} ms a step "
          f"({b / wall:.0f} samples/s unprofiled), operators {total:.1f} ms a step under the profiler")
    print("| kind | ms a step | share |\n|---|---:|---:|")
    for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]):
        print(f"| {k} | {v:.1f} | {100 * v / total:.0f} % |")
    print(f"\n{gflop:.2f} GFLOP a step ({gflop / b:.3f} a sample, 3x the forward): {gflop / wall:.0f} GFLOP/s; "
          f"this machine's GEMM 1024x1024: fp32 {fp32:.0f}, bf16 {bf16_rate:.0f} GFLOP/s "
          f"({100 * gflop / wall / (bf16_rate if bf16 else fp32):.0f} % of the {'bf16' if bf16 else 'fp32'} rate)")


# --- --levers -------------------------------------------------------------------------------------

@contextlib.contextmanager
def strided_depthwise_fp32(on: bool):
    before = backbones.FP32_STRIDED_DEPTHWISE_ON_CPU
    backbones.FP32_STRIDED_DEPTHWISE_ON_CPU = on
    try:
        yield
    finally:
        backbones.FP32_STRIDED_DEPTHWISE_ON_CPU = before


def levers(overrides, steps: int, warmup: int, repeats: int) -> None:
    base = load(overrides)
    _, batches = cached_batches(base)
    arms = {}
    # bf16 only where the CPU computes it: emulated, its arms would time the emulation
    precisions = ("32-true", "bf16-mixed") if cpu_bf16_native() or torch.cuda.is_available() else ("32-true",)
    for precision in precisions:
        p = "fp32" if precision == "32-true" else "bf16"
        before = dict(precision=precision, fused=False, relu6=True, dw=False)
        arms[f"{p}: as before the levers"] = before
        arms[f"{p}: + ReLU6 not in place"] = {**before, "relu6": False}
        arms[f"{p}: + fused Adam"] = {**before, "fused": True}
        if p == "bf16":
            arms[f"{p}: + strided depthwise in fp32"] = {**before, "dw": True}
        arms[f"{p}: all levers"] = dict(precision=precision, fused=True, relu6=False, dw=p == "bf16")
    rates: dict[str, list[float]] = {k: [] for k in arms}
    for _ in range(repeats):
        for name, arm in arms.items():
            cfg = load([*overrides, f"model.optimizer.fused={str(arm['fused']).lower()}"])
            with strided_depthwise_fp32(arm["dw"]):
                rates[name].append(fit(cfg, InMemory(batches), steps, warmup, arm["precision"], arm["relu6"]))
    ref = {p: statistics.median(rates[f"{p}: as before the levers"]) for p in ("fp32", "bf16")
           if f"{p}: as before the levers" in rates}
    print(f"\nlevers, in memory, batch {len(batches[0]['state'])}, median of {repeats} alternated runs of {steps} "
          f"steps "
          f"(CPU {describe_cpu()}; {' '.join(overrides)}):")
    print("| configuration | samples/s | runs | against the same precision before | against fp32 before |")
    print("|---|---:|---|---:|---:|")
    for name, r in rates.items():
        p = name.split(":")[0]
        med = statistics.median(r)
        print(f"| {name} | {med:.0f} | {', '.join(f'{x:.0f}' for x in r)} | {med / ref[p]:.2f}x | "
              f"{med / ref['fp32']:.2f}x |")


# --- --processes ----------------------------------------------------------------------------------

class Window(L.Callback):
    """Samples of the batches that end inside [start, start + seconds] (wall clock, shared by the processes
    of an arm), then stops the fit; ``late`` if ``warmup`` steps had not ended when the window opened."""

    def __init__(self, start: float, seconds: float, warmup: int = 5):
        self.start, self.end, self.warmup, self.samples, self.late = start, start + seconds, warmup, 0, False

    def on_train_batch_end(self, trainer, module, outputs, batch, batch_idx):
        now = time.time()
        if self.start <= now <= self.end:
            self.samples += len(batch["state"])
            self.late |= trainer.global_step <= self.warmup
        elif now > self.end:
            self.late |= self.samples == 0
            trainer.should_stop = True


def process_child(overrides, kind: str, n: int, start: float, seconds: float) -> None:
    """One arm's process: ``ddp`` (rank 0 prints the arm's global rate) or ``solo`` (one process of n)."""
    from mtp.run.distributed import DDPStrategy

    cfg = load(overrides)
    batches = torch.load(os.environ["MTP_BENCH_BATCHES"], weights_only=True)
    if kind == "solo":
        torch.set_num_threads(max(1, (os.cpu_count() or 1) // n))
    batches = [{k: v[: len(v) // n] for k, v in b.items()} for b in batches]
    torch.manual_seed(0)
    model = build_model(cfg)
    window = Window(start, seconds)
    extra = dict(strategy=DDPStrategy(find_unused_parameters=False), devices=n) if kind == "ddp" else dict(devices=1)
    trainer = L.Trainer(accelerator="cpu", precision=trainer_precision(cfg.trainer.precision, "cpu"),
                        max_steps=10 ** 6, limit_val_batches=0, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[window],
                        use_distributed_sampler=False, **extra)
    trainer.fit(model, InMemory(batches))
    if window.late:
        print("LATE", flush=True)
    elif trainer.global_rank == 0:
        print(f"RATE {window.samples * (n if kind == 'ddp' else 1) / seconds:.1f} threads {torch.get_num_threads()}",
              flush=True)


def processes(overrides, n: int, repeats: int, seconds: float = 30.0, lead: float = 60.0) -> None:
    """Alternate the arms; each is its own process(es), started ``lead`` s before its window opens."""
    import subprocess
    import sys
    import tempfile

    cfg = load(overrides)
    _, batches = cached_batches(cfg)
    tensors = [{k: v for k, v in b.items() if torch.is_tensor(v)} for b in batches]
    b = len(tensors[0]["state"])
    if b % n:
        raise SystemExit(f"--processes {n}: the batch ({b}) must split evenly over the processes")
    rates: dict[str, list[float]] = {"1 process": [], f"{n} processes, DDP (gloo)": [],
                                     f"{n} independent processes (no gradient exchange)": []}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "batches.pt")
        torch.save(tensors, path)
        env = {**os.environ, "MTP_BENCH_BATCHES": path}
        for _ in range(repeats):
            for arm, (kind, count, launches) in zip(rates, [("solo", 1, 1), ("ddp", n, 1), ("solo", n, n)]):
                start = time.time() + lead
                cmd = [sys.executable, __file__, "--_child", kind, "--_n", str(count), "--_start", str(start),
                       "--_seconds", str(seconds), *overrides]
                procs = [subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                         for _ in range(launches)]
                outs = [p.communicate()[0] for p in procs]
                if any("LATE" in o for o in outs):
                    raise SystemExit(f"--processes: the arm '{arm}' was still warming up when its window opened: "
                                     f"raise --lead (now {lead:.0f} s)")
                got = [float(line.split()[1]) for o in outs for line in o.splitlines() if line.startswith("RATE ")]
                if len(got) != launches or any(p.returncode for p in procs):
                    raise SystemExit(f"--processes: the arm '{arm}' failed (exit {[p.returncode for p in procs]})")
                rates[arm].append(sum(got))
    ref = statistics.median(rates["1 process"])
    print(f"\nprocesses, in memory, global batch {b}, {seconds:.0f} s windows, median of {repeats} alternated runs "
          f"(CPU {describe_cpu()}, {os.cpu_count()} cores; {' '.join(overrides)}):")
    print("| arm | samples/s | runs | against 1 process |\n|---|---:|---|---:|")
    for arm, r in rates.items():
        med = statistics.median(r)
        print(f"| {arm} | {med:.0f} | {', '.join(f'{x:.0f}' for x in r)} | {med / ref:.2f}x |")


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--profile", action="store_true")
    p.add_argument("--levers", action="store_true")
    p.add_argument("--before", action="store_true", help="with --profile: the step before the levers")
    p.add_argument("--processes", type=int, default=0, help="N processes of one core against one of all cores")
    p.add_argument("--seconds", type=float, default=30.0, help="with --processes: each arm's window")
    p.add_argument("--lead", type=float, default=60.0, help="with --processes: from an arm's start to its window")
    for hidden, kind in (("--_child", str), ("--_n", int), ("--_start", float), ("--_seconds", float)):
        p.add_argument(hidden, type=kind, help=argparse.SUPPRESS)
    p.add_argument("overrides", nargs="*")
    a = p.parse_args()
    if a._child:
        return process_child(a.overrides, a._child, a._n, a._start, a._seconds)
    if a.processes:
        return processes(a.overrides, a.processes, a.repeats, a.seconds, a.lead)
    if a.levers:
        return levers(a.overrides, a.steps, a.warmup, a.repeats)
    cfg = load(a.overrides)
    dm, cached = cached_batches(cfg)
    precision = trainer_precision(cfg.trainer.precision, cfg.trainer.accelerator)
    if a.profile:
        profile(a.overrides, cached, a.steps, precision.startswith("bf16"), a.before)
        lit = fit(cfg, InMemory(cached), 20, a.warmup)
        print(f"Lightning's loop on the same batches: {lit:.0f} samples/s")
        return
    mem = fit(cfg, InMemory(cached), a.steps, a.warmup)
    shards = fit(cfg, dm, a.steps, a.warmup)
    gpu = ""
    if torch.cuda.is_available():
        gpu = f"   {torch.cuda.get_device_name()}: peak {torch.cuda.max_memory_allocated() / 2 ** 30:.2f} GiB allocated"
    print(f"in-memory {mem:7.1f} samples/s   shards {shards:7.1f} samples/s   ratio {shards / mem:.2f}{gpu}   "
          f"precision {precision}   CPU {describe_cpu()}   ({' '.join(a.overrides)})")


if __name__ == "__main__":
    main()
