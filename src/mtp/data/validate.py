"""What a source read is checked before anything uses it: finite, plausible numbers.

A NaN lane point once made OpenCV's polyline simplification spin forever, and a 1e30 m position
or a 1e9 m/s speed turns every metric into noise. :func:`validate_scene` looks at every map
element and every track of a :class:`~mtp.data.scene.Scene`:

- lane centerlines and boundaries, drivable-area and crosswalk polygons: every point finite and
  within ``max_abs_coord_m`` of the origin;
- tracks, at their valid steps: position finite and within ``max_abs_coord_m``, heading finite,
  velocity (where the source has one) finite and below ``max_speed_mps``, and the speed implied by
  consecutive valid positions below ``max_speed_mps``; box sizes finite and positive.

``on_error``: ``skip_scene`` (default) refuses the whole scene with a one-line reason naming the
field and the lane / track id; ``drop`` removes the bad lane or polygon, or makes the bad track
invalid at every step, and keeps the scene. Either way the issues are returned so precompute can
count them in the manifest (``skipped_scenes``, ``dropped``).
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mtp.data.scene import Scene, VectorMap

ON_ERROR = ("skip_scene", "drop")


class SceneError(ValueError):
    """A scene that failed validation (``on_error=skip_scene``); the message names what and where."""


@dataclass(frozen=True)
class ValidationConfig:
    max_abs_coord_m: float = 1e8      # UTM northings reach 1e7 m; 1e30 does not happen in a map
    max_speed_mps: float = 100.0      # 360 km/h: beyond it a track jumps (an id switch) or is corrupt
    on_error: str = "skip_scene"      # skip_scene | drop

    def __post_init__(self):
        if self.on_error not in ON_ERROR:
            raise ValueError(f"data.validation.on_error must be one of {'|'.join(ON_ERROR)}, got '{self.on_error}'")
        if not (self.max_abs_coord_m > 0 and self.max_speed_mps > 0):
            raise ValueError("data.validation: max_abs_coord_m and max_speed_mps must be > 0")


def _bad_points(points: np.ndarray, limit: float) -> str | None:
    pts = np.asarray(points, float)
    if not np.isfinite(pts).all():
        return f"{int((~np.isfinite(pts)).any(axis=-1).sum())} non-finite points"
    if len(pts) and np.abs(pts).max() > limit:
        return f"a coordinate of {np.abs(pts).max():.3g} m (beyond ±{limit:.0e} m)"
    return None


def _map_issues(vmap: VectorMap, cfg: ValidationConfig):
    """[(issue, kind, key)] for lanes (key = id) and polygons (key = index)."""
    out = []
    for lid, lane in vmap.lanes.items():
        for name in ("centerline", "left_boundary", "right_boundary"):
            why = _bad_points(getattr(lane, name), cfg.max_abs_coord_m)
            if why:
                out.append((f"lane {lid}: {name} has {why}", "lane", lid))
                break
    for kind in ("drivable_areas", "crosswalks"):
        for i, poly in enumerate(getattr(vmap, kind)):
            why = _bad_points(poly, cfg.max_abs_coord_m)
            if why:
                out.append((f"{kind}[{i}] has {why}", kind, i))
    return out


def _track_issues(scene: Scene, cfg: ValidationConfig):
    """[(issue, track row)]."""
    tr, out = scene.tracks, []
    for n in range(tr.num_tracks):
        v = tr.valid[n]
        tid = tr.ids[n]
        pos = tr.position[n][v]
        why = _bad_points(pos, cfg.max_abs_coord_m)
        if why:
            out.append((f"track {tid}: position has {why}", n))
            continue
        if not np.isfinite(tr.heading[n][v]).all():
            out.append((f"track {tid}: heading is not finite at {int((~np.isfinite(tr.heading[n][v])).sum())} "
                        f"valid steps", n))
            continue
        if not (np.isfinite(tr.size[n]).all() and (tr.size[n] > 0).all()):
            out.append((f"track {tid}: box size {tr.size[n].tolist()} is not finite and positive", n))
            continue
        if tr.velocity is not None:
            vel = tr.velocity[n][v]
            speed = np.linalg.norm(vel, axis=-1)
            if not np.isfinite(vel).all() or (len(speed) and speed.max() > cfg.max_speed_mps):
                worst = speed[np.isfinite(speed)].max(initial=0.0) if np.isfinite(vel).all() else float("nan")
                out.append((f"track {tid}: velocity of {worst:.3g} m/s (non-finite or beyond {cfg.max_speed_mps:g})", n))
                continue
        steps = np.flatnonzero(v)
        if len(steps) > 1:
            gap = np.diff(steps) * scene.dt
            jump = np.linalg.norm(np.diff(tr.position[n][steps], axis=0), axis=-1) / gap
            if jump.max() > cfg.max_speed_mps:
                k = int(np.argmax(jump))
                out.append((f"track {tid}: moves {jump[k]:.3g} m/s between steps {steps[k]} and {steps[k + 1]} "
                            f"(beyond {cfg.max_speed_mps:g})", n))
    return out


def validate_scene(scene: Scene, cfg: ValidationConfig = ValidationConfig()) -> tuple[Scene, dict]:
    """(the scene, cleaned where ``on_error=drop``, and ``{"issues": [...], "dropped": {kind: n}}``).
    With ``on_error=skip_scene`` any issue raises :class:`SceneError` naming the first ones."""
    map_issues, track_issues = _map_issues(scene.map, cfg), _track_issues(scene, cfg)
    issues = [m[0] for m in map_issues] + [t[0] for t in track_issues]
    if not issues:
        return scene, {"issues": [], "dropped": {}}
    if cfg.on_error == "skip_scene":
        more = f" (and {len(issues) - 2} more)" if len(issues) > 2 else ""
        raise SceneError(f"scene {scene.id}: {'; '.join(issues[:2])}{more}")
    bad_lanes = {key for _, kind, key in map_issues if kind == "lane"}
    bad_polys = {kind: {key for _, k, key in map_issues if k == kind} for kind in ("drivable_areas", "crosswalks")}
    vmap = dataclasses.replace(
        scene.map, lanes={lid: lane for lid, lane in scene.map.lanes.items() if lid not in bad_lanes},
        drivable_areas=[p for i, p in enumerate(scene.map.drivable_areas) if i not in bad_polys["drivable_areas"]],
        crosswalks=[p for i, p in enumerate(scene.map.crosswalks) if i not in bad_polys["crosswalks"]])
    tracks = scene.tracks
    if track_issues:
        rows = [n for _, n in track_issues]
        valid, position = tracks.valid.copy(), tracks.position.copy()
        valid[rows], position[rows] = False, np.nan   # never drawn, never a sample, never a speed bound
        tracks = dataclasses.replace(tracks, valid=valid, position=position)
    dropped = {"lanes": len(bad_lanes), "polygons": sum(len(v) for v in bad_polys.values()), "tracks": len(track_issues)}
    return dataclasses.replace(scene, map=vmap, tracks=tracks), {"issues": issues,
                                                                 "dropped": {k: v for k, v in dropped.items() if v}}


class ValidatedSource:
    """A source whose scenes come out validated (:func:`validate_scene`); ``last_report`` holds the
    issues of the last scene loaded. Pickles with its source (loader and precompute workers)."""

    def __init__(self, source, cfg: ValidationConfig = ValidationConfig()):
        self.source, self.cfg, self.last_report = source, cfg, {"issues": [], "dropped": {}}

    def __getattr__(self, name):   # name, dt, scene_ids, official_split, skipped, …
        if name == "source":
            raise AttributeError(name)
        return getattr(self.source, name)

    def load(self, scene_id: str) -> Scene:
        scene, self.last_report = validate_scene(self.source.load(scene_id), self.cfg)
        return scene
