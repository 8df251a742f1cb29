"""Instructions per dense raster, counted by valgrind's callgrind: a measure of rasterizer changes that
does not move with the machine's load (wall-clock rates on a shared VM vary by ±15 % and more).

    python benchmarks/raster_instructions.py [--n 1000]

Runs this script under ``valgrind --tool=callgrind`` twice, rendering 0 and N rasters of the dense
benchmark scene (``raster_throughput.dense_scene``, 300x300 at 0.2 m/px), and prints the difference of
the two instruction counts divided by N. Needs valgrind (Debian: ``apt install valgrind``); takes
about 3 minutes for N = 1000.
"""
import argparse
import re
import subprocess
import sys
import tempfile
from pathlib import Path


def render(n: int) -> None:
    sys.path.insert(0, str(Path(__file__).parent))
    import cv2
    import numpy as np

    from mtp.data.raster import RasterConfig, SceneRasterizer
    from mtp.data.samples import SampleConfig, cut_samples
    from raster_throughput import dense_scene

    cv2.setNumThreads(1)
    scene = dense_scene()
    rz = SceneRasterizer(scene, RasterConfig())
    f = cut_samples(scene, SampleConfig(stride=1))
    buf = np.zeros((300, 300, 3), np.uint8)
    for i, t in list(zip(f["track_index"], f["t"]))[:n]:
        rz.render(int(i), int(t), buf)


def count(n: int) -> int:
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={tmp}/cg.out", sys.executable,
                            __file__, "--render", str(n)], capture_output=True, text=True)
    m = re.search(r"Collected\s*:\s*(\d+)", r.stderr)
    if r.returncode != 0 or not m:
        raise SystemExit(f"valgrind failed (rc {r.returncode}): {r.stderr.strip().splitlines()[-1:]}")
    return int(m.group(1))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--render", type=int, default=None, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.render is not None:
        render(a.render)
        return
    base, full = count(0), count(a.n)
    print(f"{(full - base) / a.n / 1e6:.2f} M instructions per dense raster (300x300, 0.2 m/px; N = {a.n})")


if __name__ == "__main__":
    main()
