"""Samples per second the DataModule delivers from precomputed shards.

    python benchmarks/loader_throughput.py [--workers 2] [--batch-size 64] [raster / data overrides]

Precomputes the default synthetic world at the paper's 300x300 (or reuses it), then times
two full passes over the training split after a warm-up batch. The training loop only has
to consume batches, so this is the ceiling the model sees.
"""
import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

from hydra import compose, initialize_config_dir  # noqa: E402

from mtp.run.builders import build_datamodule, ensure_dataset  # noqa: E402


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--batch-size", type=int, default=64)
    p.add_argument("--passes", type=int, default=2)
    p.add_argument("overrides", nargs="*", help="Hydra overrides of precompute.yaml")
    a = p.parse_args()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("precompute", a.overrides)
    out = ensure_dataset(cfg)
    dm = build_datamodule(cfg, out)
    dm.batch_size, dm.num_workers, dm.persistent_workers = a.batch_size, a.workers, a.workers > 0
    dm.setup()
    loader = dm.train_dataloader()
    n, start = 0, None
    for _ in range(a.passes):
        for batch in loader:
            batch["raster"] = batch["raster"].float().div_(255.0)  # as the model does
            if start is None:
                start = time.perf_counter()  # after the first batch: workers are up
                continue
            n += len(batch["index"])
    rate = n / (time.perf_counter() - start)
    shape = tuple(batch["raster"].shape[1:])
    print(f"{rate:.0f} samples/s  raster {shape}  batch {a.batch_size}  workers {a.workers}  "
          f"({n} samples timed, {out.name})", file=sys.stdout)


if __name__ == "__main__":
    main()
