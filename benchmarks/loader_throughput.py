"""Samples per second the DataModule delivers from precomputed shards.

    python benchmarks/loader_throughput.py [--workers 2] [--batch-size 64] [--mix 32] [raster / data overrides]

Precomputes the default synthetic world at the paper's 300x300 (or reuses it), then times
two full passes over the training split after a warm-up batch. The training loop only has
to consume batches, so this is the ceiling the model sees. ``--mix K``: the training order's
shuffle window (``data.loader.mix_shards``; 1 = shard by shard). Prints each loader worker's
memory after the first batch and at the end (``/proc/<pid>/smaps_rollup``: Pss, its
proportional share of resident memory, pages shared with the parent after the fork counted by
share, and Pss_Anon, the part not backed by files), and how many shards a batch mixes.
``--no-float`` leaves out the uint8 -> float conversion in the consuming process (on a GPU the
model does it on the device), so the rate is the workers' alone.
"""
import argparse
import os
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
    p.add_argument("--mix", type=int, default=None, help="data.loader.mix_shards (default: the config's)")
    p.add_argument("--no-float", action="store_true", help="no uint8 -> float conversion in the main process")
    p.add_argument("overrides", nargs="*", help="Hydra overrides of precompute.yaml")
    a = p.parse_args()
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("precompute", a.overrides)
    out = ensure_dataset(cfg)
    dm = build_datamodule(cfg, out, **({} if a.mix is None else {"mix_shards": a.mix}))
    dm.batch_size, dm.num_workers, dm.persistent_workers = a.batch_size, a.workers, a.workers > 0
    dm.setup()
    loader = dm.train_dataloader()
    n, start, shards_per_batch, first_rss = 0, None, [], None
    starts = dm.datasets["train"].starts
    for _ in range(a.passes):
        it = iter(loader)
        for batch in it:
            if not a.no_float:
                batch["raster"] = batch["raster"].float().div_(255.0)  # as the model does
            shards_per_batch.append(len(set((starts.searchsorted(batch["index"].numpy(), side="right") - 1).tolist())))
            if start is None:
                start = time.perf_counter()  # after the first batch: workers are up
                first_rss = worker_rss(it)
                continue
            n += len(batch["index"])
        last_rss = worker_rss(it)
    rate = n / (time.perf_counter() - start)
    shape = tuple(batch["raster"].shape[1:])
    print(f"{rate:.0f} samples/s  raster {shape}  batch {a.batch_size}  workers {a.workers}  mix_shards "
          f"{dm.mix_shards}  ({n} samples timed, {len(dm.datasets['train'].sizes)} train shards, {out.name})")
    print(f"shards per batch: mean {sum(shards_per_batch) / len(shards_per_batch):.1f}, max {max(shards_per_batch)}")
    for k, (a0, a1) in enumerate(zip(first_rss, last_rss)):
        print(f"worker {k}: Pss {a0[0]:.0f} -> {a1[0]:.0f} MiB, Pss_Anon {a0[1]:.0f} -> {a1[1]:.0f} MiB "
              f"(after the first batch -> at the end)")


def worker_rss(it) -> list[tuple[float, float]]:
    """(Pss, Pss_Anon) in MiB of each worker process of a DataLoader iterator (none in-process)."""
    out = []
    for w in getattr(it, "_workers", []):
        fields = {}
        for line in Path(f"/proc/{w.pid}/smaps_rollup").read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("Pss", "Pss_Anon"):
                fields[key] = int(value.split()[0]) / 1024
        out.append((fields.get("Pss", 0.0), fields.get("Pss_Anon", 0.0)))
    return out


if __name__ == "__main__":
    main()
