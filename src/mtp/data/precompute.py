"""Render every sample of a source once and write shards plus a manifest.

Scenes are split 3:1:1 (configurable) into train/val/test **by scene**, so neighbouring
timesteps of one scene never straddle splits. Each shard holds the samples of a fixed
group of scenes of one split; shard ``k`` of a split always holds the same scenes, so a run
killed at any point and started again skips the shards already on disk (each one was
renamed into place whole) and ends with the same content as an uninterrupted run.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import multiprocessing as mp
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mtp.data.lanes import LaneConfig, LaneGraph, candidate_paths, follow_costs
from mtp.data.raster import RasterConfig, SceneRasterizer
from mtp.data.samples import MANEUVER_NAMES, SampleConfig, cut_samples
from mtp.data.store import (SCHEMA_VERSION, Shard, ShardError, atomic_write_json, encode_raster, read_manifest,
                            write_shard)

log = logging.getLogger(__name__)
SPLITS = ("train", "val", "test")


class ManifestMismatch(ValueError):
    pass


@dataclass(frozen=True)
class DatasetSpec:
    """Everything that decides the content of a precomputed dataset (and nothing else)."""

    name: str
    source: dict
    samples: SampleConfig
    raster: RasterConfig
    split: dict
    codec: str = "zlib"
    scenes_per_shard: int = 2
    lanes: dict | None = None  # mtp.data.lanes.LaneConfig settings, for lane-following rasters

    @classmethod
    def from_config(cls, data: dict, raster: dict) -> "DatasetSpec":
        """From the plain (resolved) ``data`` and ``raster`` config nodes."""
        samples = dict(data["samples"], actor_types=tuple(data["samples"]["actor_types"]))
        raster = dict(raster, actor_position=tuple(raster["actor_position"]))
        return cls(name=data["name"], source=data["source"], samples=SampleConfig(**samples),
                   raster=RasterConfig(**raster), split=data["split"], codec=data["store"]["codec"],
                   scenes_per_shard=int(data["store"]["scenes_per_shard"]), lanes=data.get("lanes"))

    def to_dict(self) -> dict:
        d = asdict(self)
        d["schema_version"] = SCHEMA_VERSION
        return json.loads(json.dumps(d, sort_keys=True, default=list))

    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:12]

    def default_dir(self, root: Path) -> Path:
        return Path(root) / f"{self.name}-{self.hash()}"


def assign_splits(scene_ids: list[str], ratios=(3, 1, 1), seed: int = 0,
                  official: dict[str, str | None] | None = None) -> dict[str, str]:
    """scene id -> split. ``official`` (id -> split or None) wins where it names one; the rest
    are shuffled with ``seed`` and cut by the ratios (largest-remainder rounding)."""
    out = {}
    rest = []
    for sid in sorted(scene_ids):
        split = (official or {}).get(sid)
        if split is not None:
            if split not in SPLITS:
                raise ValueError(f"scene {sid}: official split '{split}' is not one of {SPLITS}")
            out[sid] = split
        else:
            rest.append(sid)
    r = np.asarray(ratios, float)
    if r.shape != (3,) or (r < 0).any() or r.sum() <= 0:
        raise ValueError(f"data.split.ratios must be three non-negative numbers, got {list(ratios)}")
    exact = r / r.sum() * len(rest)
    counts = np.floor(exact).astype(int)
    for i in np.argsort(-(exact - counts), kind="stable")[: len(rest) - counts.sum()]:
        counts[i] += 1
    order = np.random.default_rng(seed).permutation(len(rest))
    bounds = np.cumsum(counts)
    for rank, idx in enumerate(order):
        out[rest[idx]] = SPLITS[int(np.searchsorted(bounds, rank, side="right"))]
    return out


@dataclass(frozen=True)
class ShardJob:
    file: str
    split: str
    scene_ids: tuple


def plan(scene_splits: dict[str, str], scenes_per_shard: int) -> list[ShardJob]:
    jobs = []
    for split in SPLITS:
        ids = sorted(s for s, sp in scene_splits.items() if sp == split)
        for k in range(0, len(ids), scenes_per_shard):
            jobs.append(ShardJob(f"{split}-{k // scenes_per_shard:05d}.shard", split, tuple(ids[k:k + scenes_per_shard])))
    return jobs


def render_scene(scene, samples: SampleConfig, raster: RasterConfig, codec: str, lanes: dict | None = None):
    """Samples of one scene and their encoded (C, S, S) rasters. Lane-following rasters
    (``raster.followed_lane``) keep the samples that followed a candidate lane and draw it."""
    fields = cut_samples(scene, samples)
    paths = None
    if raster.followed_lane != "none":
        fields, paths = followed_lanes(scene, fields, samples.horizon, LaneConfig(**(lanes or {})))
    rasterizer = SceneRasterizer(scene, raster)
    buf = np.zeros((raster.size, raster.size, raster.channels), np.uint8)
    blobs = [encode_raster(rasterizer.render(int(i), int(t), buf, None if paths is None else paths[k])
                           .transpose(2, 0, 1), codec)
             for k, (i, t) in enumerate(zip(fields["track_index"], fields["t"]))]
    k = len(fields["t"])
    fields["scene_id"] = np.array([scene.id] * k, dtype=f"<U{max(len(scene.id), 1)}")
    ids = [scene.tracks.ids[i] for i in fields["track_index"]]
    fields["track_id"] = np.array(ids, dtype=f"<U{max([len(x) for x in ids] + [1])}")
    return fields, blobs


def _run_job(args) -> dict:
    import cv2

    cv2.setNumThreads(1)  # the pool already uses every core
    source, spec, out_dir, job = args
    parts, blobs, no_future = [], [], []
    for sid in job.scene_ids:
        scene = source.load(sid)
        if scene.meta.get("has_future") is False:
            no_future.append(sid)
        fields, b = render_scene(scene, spec.samples, spec.raster, spec.codec, spec.lanes)
        parts.append(fields)
        blobs += b
    merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    info = {"split": job.split, "scenes": list(job.scene_ids), "scenes_without_future": no_future}
    merged["info"] = np.array(json.dumps(info))
    write_shard(Path(out_dir) / job.file, blobs, merged, spec.codec,
                (spec.raster.channels, spec.raster.size, spec.raster.size))
    return summarize(Path(out_dir) / job.file)


def followed_lanes(scene, fields: dict, horizon: int, cfg: LaneConfig):
    """Keep the samples whose actor followed one of its candidate lanes (mean distance of its true
    future to the path at most ``cfg.max_follow_offset_m``); add ``lane_candidates`` (how many it had)
    and ``lane_probability`` (the followed one's score). Returns the fields and the followed paths."""
    tr, graph = scene.tracks, LaneGraph(scene.map)
    keep, paths, counts, probs = [], [], [], []
    for k, (i, t) in enumerate(zip(fields["track_index"], fields["t"])):
        i, t = int(i), int(t)
        cands = candidate_paths(graph, tr.position[i, t], float(tr.heading[i, t]), float(fields["state"][k, 0]), cfg)
        costs = follow_costs(cands, tr.position[i, t + 1:t + 1 + horizon], tr.valid[i, t + 1:t + 1 + horizon])
        if not len(costs) or costs.min() > cfg.max_follow_offset_m:
            continue
        j = int(np.argmin(costs))
        keep.append(k)
        paths.append(cands[j].path)
        counts.append(len(cands))
        probs.append(cands[j].probability)
    keep = np.array(keep, np.int64)
    out = {name: v[keep] for name, v in fields.items()}
    out["lane_candidates"] = np.array(counts, np.int8)
    out["lane_probability"] = np.array(probs, np.float32)
    return out, paths


def summarize(path: Path) -> dict:
    shard = Shard(path)
    info = shard.info
    counts = np.bincount(shard.fields["maneuver"].astype(int), minlength=3)
    return {"file": path.name, "split": info["split"], "samples": len(shard), "bytes": path.stat().st_size,
            "scenes": info["scenes"], "scenes_without_future": info["scenes_without_future"],
            "maneuvers": dict(zip(MANEUVER_NAMES, counts.tolist()))}


def _totals(shards: list[dict]) -> dict:
    out = {}
    for split in SPLITS:
        rows = [s for s in shards if s["split"] == split]
        samples = sum(s["samples"] for s in rows)
        out[split] = {"samples": samples, "scenes": sum(len(s["scenes"]) for s in rows),
                      "scenes_without_future": sorted(x for s in rows for x in s["scenes_without_future"]),
                      "bytes": sum(s["bytes"] for s in rows),
                      "maneuvers": {m: sum(s["maneuvers"][m] for s in rows) for m in MANEUVER_NAMES}}
    return out


def precompute(source, spec: DatasetSpec, out_dir: Path, workers: int = 2, overwrite: bool = False,
               progress: bool = True) -> dict:
    """Make (or finish) the dataset in ``out_dir``; returns the manifest."""
    from tqdm import tqdm

    out_dir = Path(out_dir)
    wanted = spec.hash()
    manifest = read_manifest(out_dir)
    if manifest is not None and manifest.get("config_hash") != wanted:
        if not overwrite:
            raise ManifestMismatch(
                f"{out_dir}/manifest.json was made with another config (hash {manifest.get('config_hash')}, "
                f"this config {wanted}); use another folder or pass overwrite=true to replace it")
        shutil.rmtree(out_dir)
        manifest = None
    if manifest is not None and manifest.get("complete"):
        return manifest
    out_dir.mkdir(parents=True, exist_ok=True)
    for tmp in out_dir.glob(".*.tmp-*"):  # left by a killed run; never read
        tmp.unlink()

    ids = source.scene_ids()
    official = {s: source.official_split(s) for s in ids} if spec.split.get("official") else None
    splits = assign_splits(ids, spec.split.get("ratios", (3, 1, 1)), spec.split.get("seed", 0), official)
    jobs = plan(splits, spec.scenes_per_shard)
    base = {"schema_version": SCHEMA_VERSION, "config_hash": wanted, "config": spec.to_dict(),
            "scene_splits": splits, "shard_files": [j.file for j in jobs]}
    atomic_write_json(out_dir / "manifest.json", {**base, "complete": False})

    done, todo = {}, []
    for job in jobs:
        path = out_dir / job.file
        if path.exists():
            try:
                done[job.file] = summarize(path)
                continue
            except ShardError as e:  # cannot happen through rename, but a disk can fail
                log.warning("re-rendering %s: %s", path, e)
        todo.append(job)
    start = time.time()
    with tqdm(total=len(jobs), initial=len(done), desc=f"precompute {spec.name}", unit="shard",
              disable=not progress) as bar:
        args = [(source, spec, str(out_dir), job) for job in todo]
        if workers > 1 and len(todo) > 1:
            with mp.get_context("spawn").Pool(min(workers, len(todo))) as pool:
                for summary in pool.imap_unordered(_run_job, args):
                    done[summary["file"]] = summary
                    bar.update()
        else:
            for a in args:
                summary = _run_job(a)
                done[summary["file"]] = summary
                bar.update()
    shards = [done[j.file] for j in jobs]
    totals = _totals(shards)
    n = sum(t["samples"] for t in totals.values())
    manifest = {**base, "complete": True, "shards": shards, "splits": totals,
                "raster_shape": [spec.raster.channels, spec.raster.size, spec.raster.size],
                "bytes_per_sample": (sum(t["bytes"] for t in totals.values()) / n) if n else None,
                "seconds": round(time.time() - start, 1)}
    atomic_write_json(out_dir / "manifest.json", manifest)
    no_future = [s for t in totals.values() for s in t["scenes_without_future"]]
    if no_future:
        log.info("%d scenes have no future (e.g. AV2 test split) and gave no samples: %s", len(no_future),
                 ", ".join(no_future[:5]))
    return manifest


def ensure(spec: DatasetSpec, out_dir: Path, make_source, workers: int = 2, overwrite: bool = False,
           progress: bool = True) -> dict:
    """The manifest of a complete dataset for ``spec`` in ``out_dir``, precomputing it (with the
    source ``make_source()`` builds) unless it is already there. Runs of a parallel sweep that need
    the same shards wait on a file lock beside the folder, so the shards are made once."""
    out_dir = Path(out_dir)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    with open(out_dir.parent / f".{out_dir.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        manifest = read_manifest(out_dir)
        if manifest is None or not manifest.get("complete") or manifest.get("config_hash") != spec.hash():
            log.info("precomputing %s into %s", spec.name, out_dir)
            manifest = precompute(make_source(), spec, out_dir, workers=workers, overwrite=overwrite,
                                  progress=progress)
    return manifest
