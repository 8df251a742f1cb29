"""Precompute throughput with 1..N processes, and its memory over a long run.

    python benchmarks/precompute_scaling.py [--scenes 200] [--workers 1 2] [--slices 0] [precompute.yaml overrides ...]

For each worker count: a fresh dataset of the first ``--scenes`` scenes of the configured
source (default: the synthetic world) in a temporary folder, timed end to end (scene
generation or reading, sample cutting, rasterizing, encoding, writing). While it runs, the
resident memory (RssAnon: the processes' own memory, not the page cache) of the main process
and of all its children together is sampled every 0.5 s; printed are its value at each
quarter of the run and the peak, so a leak shows as a rising row. ``--slices n`` also runs the
same dataset as n slices one after another plus the final manifest step and checks that every
shard is byte-identical to the single run's.
"""
import argparse
import os
import shutil
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

from hydra import compose, initialize_config_dir  # noqa: E402

from mtp.data.store import read_manifest  # noqa: E402
from mtp.run.builders import ensure_dataset  # noqa: E402


def rss_anon_mib(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("RssAnon"):
                return int(line.split()[1]) / 1024
    except (FileNotFoundError, ProcessLookupError):
        pass
    return 0.0


def children(pid: int) -> list[int]:
    out = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except FileNotFoundError:
            continue
    return out + [g for c in out for g in children(c)]


class Sampler(threading.Thread):
    def __init__(self):
        super().__init__(daemon=True)
        self.samples, self.stop = [], threading.Event()

    def run(self):
        me = os.getpid()
        while not self.stop.wait(0.5):
            kids = children(me)
            self.samples.append((rss_anon_mib(me), sum(rss_anon_mib(k) for k in kids)))


def run(overrides, out_root: Path, workers: int, slice_=None):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("precompute", [*overrides, f"paths.data_dir={out_root}", f"workers={workers}"]
                      + ([f"slice={slice_}"] if slice_ else []))
    return ensure_dataset(cfg, progress=False)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--scenes", type=int, default=200)
    p.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    p.add_argument("--slices", type=int, default=0)
    p.add_argument("overrides", nargs="*")
    a = p.parse_args()
    overrides = [f"data.max_scenes={a.scenes}", *a.overrides]
    tmp = Path(tempfile.mkdtemp(prefix="mtp-precompute-"))
    try:
        first = None
        for w in a.workers:
            sampler = Sampler()
            sampler.start()
            t0 = time.perf_counter()
            out = run(overrides, tmp / f"w{w}", w)
            dt = time.perf_counter() - t0
            sampler.stop.set()
            sampler.join()
            m = read_manifest(out)
            n = sum(s["samples"] for s in m["splits"].values())
            s = sampler.samples or [(0.0, 0.0)]
            quarters = [s[min(int(q * (len(s) - 1)), len(s) - 1)] for q in (0.25, 0.5, 0.75, 1.0)]
            print(f"workers {w}: {m['scenes']['used']} scenes, {n} samples in {dt:.1f} s = {n / dt:.0f} samples/s, "
                  f"{m['scenes']['used'] / dt:.1f} scenes/s")
            print("  RssAnon MiB main + workers at 25/50/75/100 % of the run: "
                  + ", ".join(f"{a_:.0f} + {b:.0f}" for a_, b in quarters)
                  + f"; peak {max(x for x, _ in s):.0f} + {max(y for _, y in s):.0f}")
            first = first or out
        if a.slices:
            t0 = time.perf_counter()
            for i in range(a.slices):
                run(overrides, tmp / "sliced", a.workers[-1], f"{i}/{a.slices}")
            out = run(overrides, tmp / "sliced", a.workers[-1])
            files = sorted(f.name for f in first.glob("*.shard"))
            same = all((first / f).read_bytes() == (out / f).read_bytes() for f in files)
            print(f"{a.slices} slices + manifest step: {time.perf_counter() - t0:.1f} s, {len(files)} shards, "
                  f"byte-identical to the single run: {same}")
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
