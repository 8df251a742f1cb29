"""Rasters per second on one core at the paper's 300x300 / 0.2 m/px.

    python benchmarks/raster_throughput.py [--size 300] [--resolution 0.2] [--seconds 5]

Scenes: "dense urban" = a town of 40-50 m blocks with a moving vehicle every 12 m of every
road lane (the issue's ~20 actors with 10 history frames and ~40 lanes in view); the default
synthetic world; the real Argoverse 2 scenarios in ../shared. Reports the mean number of
whole lanes (not polyline pieces) and other actors in view per raster, so "dense" is
measured, not claimed.
"""
import argparse
import time

import cv2
import numpy as np

from mtp.cli import sample_data_dir
from mtp.data.raster import RasterConfig, SceneRasterizer
from mtp.data.samples import SampleConfig, cut_samples
from mtp.data.scene import VEHICLE, Scene, Tracks
from mtp.data.sources.synthetic import SyntheticSource
from mtp.data.sources.town import build_town

AV2 = sample_data_dir() / "av2-forecasting"   # $MTP_SAMPLE_DATA or ../shared/data


def dense_scene(steps=80, spacing_m=12.0, speed_mps=8.0) -> Scene:
    town = build_town(np.random.default_rng(7), grid=(6, 6), block_m=(40.0, 50.0))
    poses = []
    for lid in town.road_lanes:
        lane = town.lanes[lid]
        for s0 in np.arange(2.0, lane.length - 2.0, spacing_m):
            s = np.clip(s0 + speed_mps * 0.1 * (np.arange(steps) - steps), 0.0, lane.length)
            poses.append([lane.pose_at(x) for x in s])
    poses = np.array(poses)
    n = len(poses)
    tracks = Tracks(ids=[str(i) for i in range(n)], object_type=[VEHICLE] * n, position=poses[..., :2],
                    heading=poses[..., 2], valid=np.ones((n, steps), bool), size=np.tile([4.5, 2.0], (n, 1)),
                    category=np.full(n, 2))
    return Scene("dense", "benchmark", 0.1, town.map, tracks)


def in_view(scene, ctx, track, t):
    centre = scene.tracks.position[track, t]
    lanes = sum(np.linalg.norm(l.centerline - centre, axis=1).min() < ctx.view_radius_m * 0.8
                for l in scene.map.lanes.values())
    tr = scene.tracks
    near = tr.valid[:, t] & (np.linalg.norm(tr.position[:, t] - centre, axis=1) < ctx.view_radius_m * 0.8)
    return lanes, int(near.sum()) - 1


def bench(name, scenes, cfg, seconds, samples=SampleConfig(stride=1)):
    jobs = []
    for scene in scenes:
        s = cut_samples(scene, samples)
        jobs += [(scene, int(i), int(t)) for i, t in zip(s["track_index"], s["t"])]
    rasterizers = {id(s): SceneRasterizer(s, cfg) for s in scenes}
    ctx = cfg.context()
    stats = np.array([in_view(sc, ctx, i, t) for sc, i, t in jobs[:: max(len(jobs) // 200, 1)]])
    buf = np.zeros((cfg.size, cfg.size, 3), np.uint8)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        sc, i, t = jobs[n % len(jobs)]
        rasterizers[id(sc)].render(i, t, buf)
        n += 1
    rate = n / (time.perf_counter() - start)
    print(f"{name:24s} {rate:7.0f} rasters/s/core  lanes in view {stats[:, 0].mean():5.1f}  "
          f"other actors in view {stats[:, 1].mean():5.1f}  ({len(jobs)} samples)")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=300)
    p.add_argument("--resolution", type=float, default=0.2)
    p.add_argument("--seconds", type=float, default=5.0)
    a = p.parse_args()
    cv2.setNumThreads(1)
    cfg = RasterConfig(size=a.size, resolution=a.resolution)
    bench("dense urban", [dense_scene()], cfg, a.seconds, SampleConfig(horizon=1, history_steps=10, stride=1))
    default = SyntheticSource(num_scenes=2, seed=0)
    bench("synthetic default", [default.load(s) for s in default.scene_ids()], cfg, a.seconds)
    if AV2.is_dir():
        from mtp.data.sources.av2 import AV2Source

        src = AV2Source(AV2)
        scenes = [src.load(s) for s in src.scene_ids()]
        for sc in scenes:  # every step with a 6 s future, not only t=49, for a longer run
            sc.current_step = None
        bench("argoverse 2 (4 scenes)", scenes, cfg, a.seconds)


if __name__ == "__main__":
    main()
