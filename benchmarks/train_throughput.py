"""Training-loop samples/s on precomputed shards vs. the same model on in-memory batches.

    python benchmarks/train_throughput.py [--steps 40] [--warmup 5] [train.yaml overrides ...]

``trainer.precision=auto`` (the presets' default) is resolved for this machine as training resolves
it (:func:`mtp.hardware.trainer_precision`); the line printed names the precision and the CPU.
Both runs use the full Lightning loop (no validation, no logging or checkpoints), the same
model config and batch size. The in-memory run cycles through batches taken from the same
shards beforehand, so it measures the model alone; the ratio shards / in-memory says whether
the input pipeline starves the model (1.0 = never).
"""
import argparse
import os
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import lightning as L  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from torch.utils.data import DataLoader  # noqa: E402

from mtp.hardware import describe_cpu, trainer_precision  # noqa: E402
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


def fit(cfg, datamodule, steps, warmup) -> float:
    torch.manual_seed(0)
    model = build_model(cfg)
    timer = Timer(warmup)
    precision = trainer_precision(cfg.trainer.precision, cfg.trainer.accelerator)
    trainer = L.Trainer(accelerator=cfg.trainer.accelerator, devices=1, precision=precision,
                        max_steps=warmup + steps, limit_val_batches=0, logger=False, enable_checkpointing=False,
                        enable_progress_bar=False, enable_model_summary=False, callbacks=[timer],
                        use_distributed_sampler=False)
    trainer.fit(model, datamodule)
    return timer.rate()


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=40)
    p.add_argument("--warmup", type=int, default=5)
    p.add_argument("overrides", nargs="*")
    a = p.parse_args()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train", [*a.overrides, "paths.run_dir=outputs/benchmarks/train_throughput"])
    dm = build_datamodule(cfg, ensure_dataset(cfg))
    dm.setup()
    cached = []
    for batch in dm.loader("train"):
        cached.append(batch)
        if len(cached) == 8:
            break
    mem = fit(cfg, InMemory(cached), a.steps, a.warmup)
    shards = fit(cfg, dm, a.steps, a.warmup)
    gpu = ""
    if torch.cuda.is_available():
        gpu = f"   {torch.cuda.get_device_name()}: peak {torch.cuda.max_memory_allocated() / 2 ** 30:.2f} GiB allocated"
    precision = trainer_precision(cfg.trainer.precision, cfg.trainer.accelerator)
    print(f"in-memory {mem:7.1f} samples/s   shards {shards:7.1f} samples/s   ratio {shards / mem:.2f}{gpu}   "
          f"precision {precision}   CPU {describe_cpu()}   ({' '.join(a.overrides)})")


if __name__ == "__main__":
    main()
