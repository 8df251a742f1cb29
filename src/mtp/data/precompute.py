"""Render every sample of a source once and write shards plus a manifest.

Scenes are split 3:1:1 (configurable) into train/val/test **by scene**, so neighbouring
timesteps of one scene never straddle splits, and each scene's split depends on its id alone (a
stable hash, :func:`assign_splits`): a scene missing from the folder moves no other scene. Each
shard holds the samples of a fixed group of scenes of one split; shard ``k`` of a split always
holds the same scenes, so a run killed at any point and started again keeps the shards already on
disk that pass their checksums (each one was renamed into place whole) and ends with the same
content as an uninterrupted run.

A scene that fails (unreadable, or refused by :mod:`mtp.data.validate`) is skipped with a one-line
reason and counted in the manifest (``skipped_scenes``; what validation removed, ``dropped_elements``;
samples left out by reason, ``dropped_samples``); the rest is finished.
:func:`check_failures` then decides whether that is an error (``data.strict``,
``data.max_failed_fraction``). ``verify=True`` re-checks every shard byte by byte against its
checksums (and a corrupt or missing manifest against the shards) and re-renders exactly the bad or
missing shards.
"""
from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import multiprocessing as mp
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from mtp.data.lanes import LaneConfig, LaneGraph, candidate_paths, follow_costs
from mtp.data.raster import RasterConfig, SceneRasterizer
from mtp.data.samples import MANEUVER_NAMES, PROTOCOL_OPTIONS, SampleConfig, cut_samples, sample_fields
from mtp.data.splits import SPLITS, assign_splits  # noqa: F401 - assign_splits: re-exported
from mtp.data.store import (CODECS, DATASET_FORMAT, MAGIC, OWN_TEMP, SCHEMA_VERSION, ForeignFolder, Shard, ShardError,
                            atomic_write_json, encode_raster, foreign_entries, is_mtp_shard, listing, read_footer,
                            read_manifest, write_shard)
from mtp.data.validate import ValidatedSource, ValidationConfig

log = logging.getLogger(__name__)


class ManifestMismatch(ValueError):
    pass


class DatasetErrors(ValueError):
    """More scenes failed than the run allows (``data.strict``, ``data.max_failed_fraction``)."""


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
    max_scenes: int | None = None  # the first N scene ids of the source (any source), None = all
    validation: ValidationConfig = ValidationConfig()

    @classmethod
    def from_config(cls, data: dict, raster: dict) -> "DatasetSpec":
        """From the plain (resolved) ``data`` and ``raster`` config nodes."""
        samples = dict(data["samples"], actor_types=tuple(data["samples"]["actor_types"]))
        raster = dict(raster, actor_position=tuple(raster["actor_position"]),
                      drop_layers=tuple(raster.get("drop_layers") or ()))
        max_scenes = data.get("max_scenes")
        if max_scenes is not None and int(max_scenes) < 1:
            raise ValueError(f"data.max_scenes must be >= 1 or null, got {max_scenes}")
        if int(data["store"]["scenes_per_shard"]) < 1:
            raise ValueError(f"data.store.scenes_per_shard must be >= 1, got {data['store']['scenes_per_shard']}")
        codec = data["store"]["codec"]
        if codec not in CODECS:
            raise ValueError(f"data.store.codec must be one of {', '.join(CODECS)} (all lossless), got '{codec}'")
        if codec == "png" and int(raster["channels"]) not in (1, 3, 4):
            raise ValueError(f"data.store.codec=png stores 1, 3 or 4 channels; raster.channels is {raster['channels']}")
        return cls(name=data["name"], source=data["source"], samples=SampleConfig(**samples),
                   raster=RasterConfig(**raster), split=data["split"], codec=data["store"]["codec"],
                   scenes_per_shard=int(data["store"]["scenes_per_shard"]), lanes=data.get("lanes"),
                   max_scenes=None if max_scenes is None else int(max_scenes),
                   validation=ValidationConfig(**(data.get("validation") or {})))

    def to_dict(self) -> dict:
        d = asdict(self)
        if not d["raster"].get("traffic_lights"):      # off: the rasters (and hashes) of before the option
            d["raster"].pop("traffic_lights", None)
        if not d["raster"].get("drop_layers"):         # every layer: the rasters (and hashes) of before the option
            d["raster"].pop("drop_layers", None)
        for key in PROTOCOL_OPTIONS:                   # off: the samples (and hashes) of before the options
            if not d["samples"].get(key):
                d["samples"].pop(key, None)
        d["schema_version"] = SCHEMA_VERSION
        return json.loads(json.dumps(d, sort_keys=True, default=list))

    def hash(self) -> str:
        return hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode()).hexdigest()[:12]

    def default_dir(self, root: Path) -> Path:
        return Path(root) / f"{self.name}-{self.hash()}"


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
            jobs.append(ShardJob(f"{split}-{k // scenes_per_shard:05d}.shard", split,
                                 tuple(ids[k:k + scenes_per_shard])))
    return jobs


def render_scene(scene, samples: SampleConfig, raster: RasterConfig, codec: str, lanes: dict | None = None):
    """Samples of one scene, their encoded (C, S, S) rasters and the samples dropped by reason.
    Lane-following rasters (``raster.followed_lane``) keep the samples that followed a candidate
    lane and draw it (the others count as ``no_followed_lane``)."""
    fields = cut_samples(scene, samples)
    paths, dropped = None, {}
    if raster.followed_lane != "none":
        n = len(fields["t"])
        fields, paths = followed_lanes(scene, fields, samples.horizon, LaneConfig(**(lanes or {})))
        if n - len(fields["t"]):
            dropped["no_followed_lane"] = n - len(fields["t"])
    rasterizer = SceneRasterizer(scene, raster)
    buf = np.zeros((raster.size, raster.size, raster.channels), np.uint8)
    blobs = [encode_raster(rasterizer.render(int(i), int(t), buf, None if paths is None else paths[k])
                           .transpose(2, 0, 1), codec)
             for k, (i, t) in enumerate(zip(fields["track_index"], fields["t"]))]
    _add_ids(fields, scene.id, [scene.tracks.ids[i] for i in fields["track_index"]])
    return fields, blobs, dropped


def _add_ids(fields: dict, scene_id: str, track_ids: list[str]) -> None:
    k = len(fields["t"])
    fields["scene_id"] = np.array([scene_id] * k, dtype=f"<U{max(len(scene_id), 1)}")
    fields["track_id"] = np.array(track_ids, dtype=f"<U{max([len(x) for x in track_ids] + [1])}")


def _empty_fields(spec: DatasetSpec) -> dict:
    """The fields of a shard without samples (every scene of it skipped)."""
    out = {k: np.zeros((0, *shape), dtype) for k, (dtype, shape) in sample_fields(spec.samples).items()}
    if spec.raster.followed_lane != "none":
        out["lane_candidates"], out["lane_probability"] = np.zeros(0, np.int8), np.zeros(0, np.float32)
    _add_ids(out, "", [])
    return out


def add_counts(into: dict, counts: dict) -> dict:
    """Add ``counts`` (numbers, or dicts of them, nested) into ``into``; returns ``into``."""
    for k, v in counts.items():
        if isinstance(v, dict):
            add_counts(into.setdefault(k, {}), v)
        else:
            into[k] = into.get(k, 0) + v
    return into


def _one_line(e: BaseException) -> str:
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def _run_job(args) -> dict:
    import cv2

    cv2.setNumThreads(1)  # the pool already uses every core
    source, spec, out_dir, job = args
    source = ValidatedSource(source, spec.validation)
    parts, blobs, no_future, skipped, issues = [], [], [], {}, {}
    dropped: dict[str, dict[str, int]] = {"samples": {}, "elements": {}}
    for sid in job.scene_ids:
        try:
            scene = source.load(sid)
            fields, b, lost = render_scene(scene, spec.samples, spec.raster, spec.codec, spec.lanes)
        except Exception as e:  # one bad scene must not kill a run of thousands: skipped, counted, said
            skipped[sid] = _one_line(e)
            continue
        if scene.meta.get("has_future") is False:
            no_future.append(sid)
        if source.last_report["issues"]:
            issues[sid] = source.last_report["issues"][:5]
        add_counts(dropped["samples"], lost)
        add_counts(dropped["elements"], source.last_report["dropped"])
        parts.append(fields)
        blobs += b
    merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]} if parts else _empty_fields(spec)
    info = {"split": job.split, "scenes": list(job.scene_ids), "scenes_without_future": no_future,
            "skipped_scenes": skipped, "dropped_samples": dropped["samples"], "dropped_elements": dropped["elements"],
            "issues": issues, "config_hash": spec.hash()}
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


def summarize(path: Path, verify: bool = False) -> dict:
    """The manifest entry of one shard; ``verify`` also checks every raster's bytes against its CRC."""
    shard = Shard(path)
    if verify:
        shard.verify()
    info = shard.info
    counts = np.bincount(shard.fields["maneuver"].astype(int), minlength=3)
    return {"file": path.name, "split": info["split"], "samples": len(shard), "bytes": path.stat().st_size,
            "scenes": info["scenes"], "scenes_without_future": info["scenes_without_future"],
            "skipped_scenes": info.get("skipped_scenes", {}), "dropped_samples": info.get("dropped_samples", {}),
            "dropped_elements": info.get("dropped_elements", {}),
            "issues": info.get("issues", {}), "config_hash": info.get("config_hash"),
            "maneuvers": dict(zip(MANEUVER_NAMES, counts.tolist()))}


def _totals(shards: list[dict]) -> dict:
    out = {}
    for split in SPLITS:
        rows = [s for s in shards if s["split"] == split]
        samples = sum(s["samples"] for s in rows)
        out[split] = {"samples": samples, "scenes": sum(len(s["scenes"]) - len(s["skipped_scenes"]) for s in rows),
                      "skipped_scenes": sum(len(s["skipped_scenes"]) for s in rows),
                      "scenes_without_future": sorted(x for s in rows for x in s["scenes_without_future"]),
                      "bytes": sum(s["bytes"] for s in rows),
                      "maneuvers": {m: sum(s["maneuvers"][m] for s in rows) for m in MANEUVER_NAMES}}
    return out


def _existing(out_dir: Path, job: ShardJob, spec: DatasetSpec, recorded: dict | None = None) -> dict | None:
    """The summary of a shard already on disk if every byte passes its CRC and it was made with
    this config for this job's scenes, else None (the file, one of ours, is removed to be rendered
    again). A file of that name that mtp did not write is a :class:`ForeignFolder`, left as it is."""
    path = out_dir / job.file
    if not path.exists() and not path.is_symlink():
        return None
    if not _own_shard_file(path, (recorded or {}).get(job.file)):
        raise ForeignFolder(f"{path}: not a shard mtp wrote (no mtp header, and not the size the manifest recorded); "
                            f"mtp will not replace a file it did not make: move it out of {out_dir}, or choose another "
                            f"data.store.dir")
    try:
        summary = summarize(path, verify=True)
        if summary["config_hash"] != spec.hash() or tuple(summary["scenes"]) != job.scene_ids:
            raise ShardError(f"{path}: made with another config or for other scenes")
        return summary
    except ShardError as e:
        log.warning("re-rendering %s: %s", path, e)
        path.unlink()
        return None


def _own_shard_file(path: Path, entry: dict | None) -> bool:
    """Whether the file at a shard's place is one mtp wrote, damaged or not: it starts with our header,
    or is a piece of it (cut short), or it is the size the manifest recorded for it (overwritten in
    place, e.g. zeroed). Never a link or a folder."""
    if path.is_symlink() or not path.is_file():
        return False
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
    if MAGIC.startswith(head):
        return True
    return isinstance(entry, dict) and entry.get("bytes") == path.stat().st_size


def _claim(out_dir: Path, overwrite: bool, verify: bool) -> dict | None:
    """The manifest of the mtp dataset in ``out_dir`` (None: a new, empty or shards-only folder, or
    one ``overwrite`` just cleared). mtp works only in a folder it made: anything else (a manifest
    that is not ours, files beside no manifest) is a :class:`ForeignFolder` before anything is
    written. ``overwrite`` removes only mtp's own files (the manifest, shards with our header, our
    temp files); every other file and every sub-folder stays."""
    if out_dir.is_symlink() and not out_dir.exists() or out_dir.exists() and not out_dir.is_dir():
        raise ForeignFolder(f"data.store.dir={out_dir}: not a folder")
    if not out_dir.exists():
        return None
    try:
        manifest = read_manifest(out_dir)
    except ForeignFolder:
        raise
    except ShardError:              # a corrupt manifest beside nothing but mtp shards
        if not verify:
            raise
        log.warning("%s/manifest.json is corrupt: rebuilding it from the shards", out_dir)
        manifest = None
    if manifest is None:
        others = foreign_entries(out_dir)
        if others:
            raise ForeignFolder(f"{out_dir}: not a dataset mtp made (no manifest.json; it holds {listing(others)}); "
                                "mtp writes datasets only into a new or empty folder or one of its own: choose "
                                "another data.store.dir")
    if overwrite:
        removed = [p for p in out_dir.iterdir() if p.name == "manifest.json" or is_mtp_shard(p)
                   or (OWN_TEMP.fullmatch(p.name) and p.is_file() and not p.is_symlink())]
        for p in removed:
            p.unlink()
        kept = [p.name for p in out_dir.iterdir()]
        log.info("overwrite: removed %d mtp files from %s%s", len(removed), out_dir,
                 f"; kept what mtp did not make: {listing(sorted(kept))}" if kept else "")
        return None
    return manifest


def parse_slice(text) -> tuple[int, int] | None:
    """``"i/n"`` (task i of n, counted from 0) -> (i, n); None for None."""
    if text is None:
        return None
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise ValueError(f"slice must be 'i/n' (task i of n, from 0), e.g. slice=0/4, got '{text}'") from None
    if n < 1 or not 0 <= i < n:
        raise ValueError(f"slice={text}: needs n >= 1 and 0 <= i < n")
    return i, n


def precompute(source, spec: DatasetSpec, out_dir: Path, workers: int = 2, overwrite: bool = False,
               progress: bool = True, verify: bool = False, part: tuple[int, int] | None = None,
               max_plan_scenes: int | None = None) -> dict:
    """Make (or finish, or with ``verify`` check and repair) the dataset in ``out_dir``; returns the
    manifest. ``overwrite`` removes the dataset's own files first (never anything else: :func:`_claim`)
    and rebuilds it. Shards kept from an earlier run always pass their checksums (every raster's, when finishing an
    interrupted run or verifying).

    ``part=(i, n)``: one task of a cluster array renders only its slice of the shards (every n-th
    shard from the i-th; each shard's content depends on its scenes alone) and writes no manifest;
    it returns what it did. A run without ``part`` afterwards checks every shard and writes the
    manifest, the same as a single run over the same scenes (anything a failed task left out it
    renders then).

    The plan (scenes per split, shards) is logged before any shard is rendered; more than
    ``max_plan_scenes`` scenes (``data.max_plan_scenes``; None: no bound) is refused before anything
    is written. A source's :meth:`~mtp.data.sources.base.SceneSource.accounting` goes into the
    manifest as ``source``."""
    out_dir = Path(out_dir)
    wanted = spec.hash()
    if part is not None and overwrite:
        raise ValueError("overwrite=true with slice=: the tasks of an array would delete each other's shards; "
                         "give the array a new data.store.dir")
    manifest = _claim(out_dir, overwrite, verify)
    if manifest is not None and manifest.get("config_hash") != wanted:
        raise ManifestMismatch(
            f"{out_dir} holds an mtp dataset of another config (hash {manifest.get('config_hash')}, this config "
            f"{wanted}); choose another data.store.dir, or pass overwrite=true to replace that dataset (its manifest "
            f"and shards only)")
    if manifest is not None and manifest.get("complete") and not verify:
        check_complete(out_dir, manifest)
        return manifest
    found = source.scene_ids()
    asked = min(len(found), spec.max_scenes or len(found))
    if max_plan_scenes is not None and asked > max_plan_scenes:      # before a single id is listed
        raise ValueError(f"{out_dir}: precompute would make {asked:,} scenes in about "
                         f"{-(-asked // spec.scenes_per_shard):,} shards, more than data.max_plan_scenes="
                         f"{max_plan_scenes:,}; if the source really holds that many, raise it (or null: no bound), "
                         f"or take fewer with data.max_scenes=")
    ids = list(found[:asked])
    from_source = {sid: why for sid, why in source.skipped().items()}
    official = {s: source.official_split(s) for s in ids} if spec.split.get("official") else None
    splits = assign_splits(ids, spec.split.get("ratios", (3, 1, 1)), spec.split.get("seed", 0), official)
    jobs = plan(splits, spec.scenes_per_shard)
    per_split = {s: sum(1 for v in splits.values() if v == s) for s in SPLITS}
    log.info("plan: %d scenes (%s) in %d shards of up to %d scenes into %s (%d scenes found, %d skipped by the "
             "source)", len(ids), ", ".join(f"{k} {v}" for k, v in per_split.items()), len(jobs),
             spec.scenes_per_shard, out_dir, len(found), len(from_source))
    out_dir.mkdir(parents=True, exist_ok=True)
    for tmp in out_dir.iterdir() if part is None else ():       # left by a killed run (the tasks of
        if OWN_TEMP.fullmatch(tmp.name) and tmp.is_file() and not tmp.is_symlink():   # an array write theirs at once)
            tmp.unlink()
    accounting = source.accounting() if hasattr(source, "accounting") else {}
    base = {"format": DATASET_FORMAT, "schema_version": SCHEMA_VERSION, "config_hash": wanted, "config": spec.to_dict(),
            "scene_splits": splits, "shard_files": [j.file for j in jobs]}
    if part is not None:
        return _precompute_part(source, spec, out_dir, jobs[part[0]::part[1]], part, workers, progress)
    atomic_write_json(out_dir / "manifest.json", {**base, "complete": False})

    # Whatever is on disk: checked byte by byte against its CRCs when finishing an interrupted run or verifying.
    recorded = {s["file"]: s for s in (manifest or {}).get("shards", [])}
    done, todo = _check_existing(out_dir, jobs, spec, progress, recorded)
    start = time.time()
    done.update(_render(source, spec, out_dir, todo, workers, progress, len(jobs), len(done)))
    shards = [done[j.file] for j in jobs]
    totals = _totals(shards)
    n = sum(t["samples"] for t in totals.values())
    skipped = {**from_source, **{sid: why for s in shards for sid, why in s["skipped_scenes"].items()}}
    dropped: dict[str, dict[str, int]] = {"dropped_samples": {}, "dropped_elements": {}}
    for s in shards:
        for kind, counts in dropped.items():
            add_counts(counts, s[kind])
    manifest = {**base, "complete": True, "shards": shards, "splits": totals,
                "scenes": {"found": len(found) + len(from_source), "asked": len(ids),
                           "used": len(ids) - sum(len(s["skipped_scenes"]) for s in shards), "skipped": len(skipped)},
                "skipped_scenes": skipped, **dropped, **({"source": accounting} if accounting else {}),
                "raster_shape": [spec.raster.channels, spec.raster.size, spec.raster.size],
                "bytes_per_sample": (sum(t["bytes"] for t in totals.values()) / n) if n else None,
                "seconds": round(time.time() - start, 1)}
    if verify:
        manifest["verified"] = {"shards": len(jobs), "re_rendered": sorted(j.file for j in todo)}
        log.info("verified %d shards of %s: %d re-rendered (%s)", len(jobs), out_dir, len(todo),
                 ", ".join(j.file for j in todo) or "none")
    atomic_write_json(out_dir / "manifest.json", manifest)
    for sid, why in list(skipped.items())[:20]:
        log.warning("skipped scene %s: %s", sid, why)
    if len(skipped) > 20:
        log.warning("... and %d more skipped scenes (manifest.json: skipped_scenes)", len(skipped) - 20)
    no_future = [s for t in totals.values() for s in t["scenes_without_future"]]
    if no_future:
        log.info("%d scenes have no future (e.g. AV2 test split) and gave no samples: %s", len(no_future),
                 ", ".join(no_future[:5]))
    return manifest


def _render(source, spec: DatasetSpec, out_dir: Path, todo: list[ShardJob], workers: int, progress: bool,
            total: int, initial: int = 0) -> dict:
    """Render ``todo`` with ``workers`` processes; {file: manifest entry}."""
    from tqdm import tqdm

    done = {}
    with tqdm(total=total, initial=initial, desc=f"precompute {spec.name}", unit="shard", disable=not progress) as bar:
        args = [(source, spec, str(out_dir), job) for job in todo]
        if workers > 1 and len(todo) > 1:
            # an executor, not a Pool: a worker that dies (killed, out of memory, an unguarded script
            # re-run by spawn) breaks it with an error here instead of being replaced while we wait forever
            with ProcessPoolExecutor(min(workers, len(todo)), mp_context=mp.get_context("spawn")) as pool:
                try:
                    for future in as_completed([pool.submit(_run_job, a) for a in args]):
                        summary = future.result()
                        done[summary["file"]] = summary
                        bar.update()
                except BrokenProcessPool:
                    raise RuntimeError(f"{out_dir}: a precompute worker process died ({len(done)} of {len(todo)} "
                                       "shards written; rerun to continue); see its message above") from None
        else:
            for a in args:
                summary = _run_job(a)
                done[summary["file"]] = summary
                bar.update()
    return done


def _check_existing(out_dir: Path, jobs: list[ShardJob], spec: DatasetSpec, progress: bool,
                    recorded: dict | None = None) -> tuple[dict, list[ShardJob]]:
    """({file: entry} of the shards on disk that pass every check, the jobs left to render);
    ``recorded``: the manifest's entries, corrected where they differ from the shard."""
    from tqdm import tqdm

    done, todo = {}, []
    with tqdm(total=len(jobs), desc=f"check {spec.name}", unit="shard", disable=not progress or not jobs) as bar:
        for job in jobs:
            summary = _existing(out_dir, job, spec, recorded)
            if summary is None:
                todo.append(job)
            else:
                done[job.file] = summary
                if job.file in (recorded or {}) and {k: recorded[job.file].get(k) for k in summary} != summary:
                    log.warning("%s: the manifest's entry did not match the shard; corrected", job.file)
            bar.update()
    return done, todo


def _precompute_part(source, spec: DatasetSpec, out_dir: Path, mine: list[ShardJob], part: tuple[int, int],
                     workers: int, progress: bool) -> dict:
    """One task's slice (see :func:`precompute`): keep its shards that pass their checksums, render
    the rest. Returns {slice, shards, rendered, samples, skipped_scenes}."""
    kept, todo = _check_existing(out_dir, mine, spec, progress)
    start = time.time()
    made = _render(source, spec, out_dir, todo, workers, progress, len(mine), len(kept))
    rows = {**kept, **made}
    log.info("slice %d/%d: %d shards (%d rendered, %d already there) in %.1f s", *part, len(mine), len(made),
             len(kept), time.time() - start)
    return {"slice": f"{part[0]}/{part[1]}", "shards": [j.file for j in mine], "rendered": sorted(made),
            "samples": sum(r["samples"] for r in rows.values()),
            "skipped_scenes": {sid: why for r in rows.values() for sid, why in r["skipped_scenes"].items()}}


def check_complete(out_dir: Path, manifest: dict) -> None:
    """Before a complete dataset is vouched for: every shard its manifest lists exists with the
    recorded size, header and footer (two small reads per shard; every raster's CRC is
    ``verify=true``'s). A mismatch is a :class:`ShardError` that names the shards and ``verify=true``."""
    bad, listed = [], manifest.get("shards")
    if not isinstance(listed, list) or [e.get("file") for e in listed] != manifest.get("shard_files"):
        bad.append("manifest.json's shard list is not the one it planned")
        listed = listed if isinstance(listed, list) else []
    for entry in listed:
        path = Path(out_dir) / str(entry.get("file"))
        try:
            size = read_footer(path)[3]
        except ShardError as e:
            bad.append(str(e).replace(f"{path}: ", f"{path.name}: "))
            continue
        if size != entry.get("bytes"):
            bad.append(f"{path.name}: {size} bytes, the manifest recorded {entry.get('bytes')}")
    if bad:
        more = f" (and {len(bad) - 2} more)" if len(bad) > 2 else ""
        raise ShardError(f"{out_dir}: the dataset is marked complete but {len(bad)} of {len(listed)} shards do not "
                         f"match manifest.json: {'; '.join(bad[:2])}{more}; repair it with `python src/precompute.py "
                         f"verify=true` and the data/raster settings that made it (re-renders only what is bad)")


def check_failures(manifest: dict, shard_dir: Path, strict: bool, max_failed_fraction: float) -> None:
    """Raise :class:`DatasetErrors` when scenes were skipped and ``strict``, or when more than
    ``max_failed_fraction`` of the scenes found were — or, where the source fails in a larger unit
    (``manifest["source"]["unit"]``: recordings), more than that share of those units."""
    skipped = manifest.get("skipped_scenes") or {}
    source = manifest.get("source") or {}
    units = source.get("skipped") or {}
    checks = [("scenes", skipped, max(int((manifest.get("scenes") or {}).get("found", len(skipped))), 1))]
    if units:
        checks.append((str(source.get("unit", "recordings")), units, max(int(source.get("found", len(units))), 1)))
    for unit, failed, found in checks:
        if not failed or not (strict or len(failed) / found > max_failed_fraction):
            continue
        first = "; ".join(f"{sid}: {why}" for sid, why in list(failed.items())[:3])
        rule = "data.strict=true" if strict else f"more than data.max_failed_fraction={max_failed_fraction:g}"
        where = "skipped_scenes" if unit == "scenes" else "source.skipped"
        raise DatasetErrors(f"{shard_dir}: {len(failed)} of {found} {unit} were skipped ({rule}): {first}"
                            f"{' …' if len(failed) > 3 else ''} (all in manifest.json: {where})")


def ensure(spec: DatasetSpec, out_dir: Path, make_source, workers: int = 2, overwrite: bool = False,
           progress: bool = True, verify: bool = False, strict: bool = False, max_failed_fraction: float = 0.05,
           part: tuple[int, int] | None = None, max_plan_scenes: int | None = None) -> dict:
    """The manifest of a complete dataset for ``spec`` in ``out_dir``, precomputing it (with the
    source ``make_source()`` builds) unless it is already there (``verify``: checked and repaired,
    ``overwrite``: rebuilt). Runs of a parallel sweep that need the same shards wait on a file lock
    beside the folder, so the shards are made once. Skipped scenes are an error under ``strict`` or
    beyond ``max_failed_fraction`` (:func:`check_failures`), every time the dataset is asked for.
    ``part=(i, n)``: only task i of n's shards, and what it did instead of a manifest (:func:`precompute`)."""
    out_dir = Path(out_dir)
    if part is not None:     # a task of an array: no lock (the tasks run at once), no manifest
        out_dir.mkdir(parents=True, exist_ok=True)
        return precompute(make_source(), spec, out_dir, workers=workers, overwrite=overwrite, progress=progress,
                          part=part, max_plan_scenes=max_plan_scenes)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    lock_path = out_dir.parent / f".{out_dir.name}.lock"
    made_lock = not lock_path.exists() and not lock_path.is_symlink()
    try:
        manifest = _ensure_locked(spec, out_dir, lock_path, make_source, workers, overwrite, progress, verify,
                                  max_plan_scenes)
    except BaseException:
        # a refused (or failed) first precompute leaves no empty lock file of ours beside the user's folder
        if made_lock and lock_path.is_file() and not lock_path.is_symlink() and lock_path.stat().st_size == 0:
            lock_path.unlink()
        raise
    check_failures(manifest, out_dir, strict, max_failed_fraction)
    return manifest


def _ensure_locked(spec: DatasetSpec, out_dir: Path, lock_path: Path, make_source, workers: int, overwrite: bool,
                   progress: bool, verify: bool, max_plan_scenes: int | None) -> dict:
    """:func:`ensure`'s work under the lock file beside the folder."""
    with open(lock_path, "a") as lock:     # "a": never truncates a file
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            if getattr(mp.current_process(), "_inheriting", False):
                # a spawned worker re-running an unguarded script: it would wait for its own parent forever
                raise SystemExit(f"error: {out_dir}: asked for by a precompute worker while it imports the main "
                                 "script; put the script's code under `if __name__ == \"__main__\":`") from None
            log.info("waiting for %s: another run is precomputing it", out_dir)
            fcntl.flock(lock, fcntl.LOCK_EX)
        manifest = None if (verify or overwrite) else read_manifest(out_dir)
        if manifest is None or not manifest.get("complete") or manifest.get("config_hash") != spec.hash():
            log.info("%s %s into %s", "verifying" if verify else "precomputing", spec.name, out_dir)
            manifest = precompute(make_source(), spec, out_dir, workers=workers, overwrite=overwrite,
                                  progress=progress, verify=verify, max_plan_scenes=max_plan_scenes)
        else:
            check_complete(out_dir, manifest)
    return manifest
