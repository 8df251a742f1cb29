"""Bytes per sample and encode / decode rates of the lossless shard codecs, one core.

    python benchmarks/store_codecs.py [--size 300] [--resolution 0.2]

Rasters are real renders: the default synthetic world and the Argoverse 2 scenarios in
../shared (every step with a 6 s future).
"""
import argparse
import time

import cv2
import numpy as np

from mtp.cli import sample_data_dir
from mtp.data.precompute import render_scene
from mtp.data.raster import RasterConfig
from mtp.data.samples import SampleConfig
from mtp.data.sources.synthetic import SyntheticSource
from mtp.data.store import CODECS, decode_raster, encode_raster

AV2 = sample_data_dir() / "av2-forecasting"   # $MTP_SAMPLE_DATA or ../shared/data


def rasters_of(scenes, cfg, limit=400):
    out = []
    for scene in scenes:
        fields, blobs = render_scene(scene, SampleConfig(stride=1), cfg, "raw")
        out += [np.frombuffer(b, np.uint8).reshape(3, cfg.size, cfg.size) for b in blobs]
    rng = np.random.default_rng(0)
    return [out[i] for i in rng.permutation(len(out))[:limit]]


def bench(name, rasters):
    for codec in CODECS:
        t0 = time.perf_counter()
        blobs = [encode_raster(r, codec) for r in rasters]
        enc = len(rasters) / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        for b in blobs:
            decode_raster(b, codec, rasters[0].shape)
        dec = len(rasters) / (time.perf_counter() - t0)
        kib = np.mean([len(b) for b in blobs]) / 1024
        print(f"{name:12s} {codec:5s} {kib:8.1f} KiB/sample  encode {enc:6.0f}/s  decode {dec:6.0f}/s")


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--size", type=int, default=300)
    p.add_argument("--resolution", type=float, default=0.2)
    a = p.parse_args()
    cv2.setNumThreads(1)
    cfg = RasterConfig(size=a.size, resolution=a.resolution)
    src = SyntheticSource(num_scenes=1, seed=0)
    bench("synthetic", rasters_of([src.load(s) for s in src.scene_ids()], cfg))
    if AV2.is_dir():
        from mtp.data.sources.av2 import AV2Source

        av2 = AV2Source(AV2)
        scenes = [av2.load(s) for s in av2.scene_ids()]
        for sc in scenes:
            sc.current_step = None
        bench("argoverse 2", rasters_of(scenes, cfg))


if __name__ == "__main__":
    main()
