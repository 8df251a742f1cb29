"""Scenes per second of each real-data reader on the sample files in ../shared/data (one core).

    python benchmarks/reader_speed.py [--repeats 10]

Times ``source.load(scene_id)`` (file read, parse, conversion to the Scene) over every sample scene,
``--repeats`` times, and prints scenes/s with the scene sizes, so reading can be compared with the
rasterizer (precompute renders ~10-300 samples per scene).
"""
import argparse
import time

from mtp.cli import sample_data_dir


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=10)
    a = p.parse_args()
    root = sample_data_dir()
    from mtp.data.sources.av2 import AV2Source
    from mtp.data.sources.scenarionet import ScenarioNetSource
    from mtp.data.sources.waymo import WaymoSource

    sources = [("argoverse 2", AV2Source(root / "av2-forecasting")),
               ("waymo open motion", WaymoSource(root / "womd" / "motion_data_one_scenario.tfrecord")),
               ("scenarionet (nuScenes)", ScenarioNetSource(root / "nuscenes-scenarionet"))]
    for name, src in sources:
        ids = src.scene_ids()
        scenes = [src.load(s) for s in ids]          # warm-up: imports, file cache
        start = time.perf_counter()
        for _ in range(a.repeats):
            for s in ids:
                src.load(s)
        rate = a.repeats * len(ids) / (time.perf_counter() - start)
        tracks = sum(s.tracks.num_tracks for s in scenes) / len(scenes)
        steps = sum(s.tracks.num_steps for s in scenes) / len(scenes)
        lanes = sum(len(s.map.lanes) for s in scenes) / len(scenes)
        print(f"{name:24s} {rate:7.1f} scenes/s  ({len(ids)} scenes; per scene {tracks:.0f} tracks x {steps:.0f} "
              f"steps, {lanes:.0f} lanes)")


if __name__ == "__main__":
    main()
