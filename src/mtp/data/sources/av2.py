"""Argoverse 2 Motion Forecasting reader (pyarrow + json; no ``av2`` package needed).

Layout: ``<root>/<split>/<scenario_id>/scenario_<scenario_id>.parquet`` plus
``log_map_archive_<scenario_id>.json`` (official), or the scenario folders directly under
``<root>``. 110 steps at 10 Hz: 0-49 observed, 50-109 the 6 s future (H = 60). Test-split
scenarios stop at step 49: they have no future and yield no samples.

AV2 has no box sizes; each object type gets a fixed nominal box (``BOX_SIZE_M``).

The map schema is shared by the Motion Forecasting, Sensor, Lidar and TbV datasets; only some map
files store each lane's ``centerline``. Where it is missing it is computed from the lane's left and
right boundaries as av2's map API does (:func:`centerline_from_boundaries`).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mtp.data.scene import BUS, CYCLIST, MOTORCYCLIST, OTHER, PEDESTRIAN, VEHICLE, LaneSegment, Scene, Tracks, VectorMap
from mtp.data.sources.base import SceneSource

OBSERVED_STEPS = 50
NUM_STEPS = 110
TYPE_MAP = {"vehicle": VEHICLE, "bus": BUS, "pedestrian": PEDESTRIAN, "cyclist": CYCLIST,
            "motorcyclist": MOTORCYCLIST}
BOX_SIZE_M = {VEHICLE: (4.5, 2.0), BUS: (12.0, 2.6), PEDESTRIAN: (0.7, 0.7), CYCLIST: (1.8, 0.7),
              MOTORCYCLIST: (2.0, 0.8), OTHER: (1.0, 1.0)}
COLUMNS = ["track_id", "object_type", "object_category", "timestep", "position_x", "position_y",
           "heading", "velocity_x", "velocity_y", "focal_track_id"]


class AV2FormatError(ValueError):
    pass


def _xy(points: list[dict], where: str) -> np.ndarray:
    try:
        return np.array([(p["x"], p["y"]) for p in points], dtype=np.float64).reshape(-1, 2)
    except (KeyError, TypeError) as e:
        raise AV2FormatError(f"{where}: expected a list of {{x, y}} points ({e})") from e


CENTERLINE_POINTS = 10   # av2's NUM_CENTERLINE_INTERP_PTS: points of a centerline computed from the boundaries


def _resample_by_chord(points: np.ndarray, n: int) -> np.ndarray:
    """``n`` points equally spaced in arc length along a (P, 2) polyline, both ends kept (the
    chordal parameterisation av2's ``interp_arc`` uses); repeated consecutive points are dropped first."""
    keep = np.r_[True, np.any(np.diff(points, axis=0) != 0, axis=1)]
    points = points[keep]
    if len(points) == 1:
        return np.repeat(points, n, axis=0)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def centerline_from_boundaries(left: np.ndarray, right: np.ndarray, n: int = CENTERLINE_POINTS) -> np.ndarray:
    """A lane's centerline from its (M, 2) left and (N, 2) right boundaries, as av2's map API computes
    it for map files that store none (``compute_midpoint_line``): both boundaries resampled to ``n``
    points equally spaced in arc length and averaged pairwise. A boundary of one point (a cul-de-sac)
    is a pivot: the midpoints between it and every point of the other boundary."""
    if len(left) == 0 or len(right) == 0:
        raise ValueError("a lane boundary has no points")
    if len(left) == 1 or len(right) == 1:
        pivot, arc = (left, right) if len(left) == 1 else (right, left)
        return 0.5 * (pivot + arc)
    return 0.5 * (_resample_by_chord(left, n) + _resample_by_chord(right, n))


def load_map(path: Path) -> VectorMap:
    try:
        raw = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as e:
        raise AV2FormatError(f"{path}: cannot read AV2 map JSON ({e})") from e
    if not isinstance(raw, dict):
        raise AV2FormatError(f"{path}: an AV2 map is a JSON object, this file holds a {type(raw).__name__}")
    for key in ("lane_segments", "drivable_areas", "pedestrian_crossings"):
        if key not in raw:
            raise AV2FormatError(f"{path}: missing key '{key}' in AV2 map")
        if not isinstance(raw[key], dict):
            raise AV2FormatError(f"{path}: '{key}' must be an object of id -> feature, got a {type(raw[key]).__name__}")
    if not raw["lane_segments"]:
        # every AV2 log map holds lanes; none means a damaged or hand-edited file, and scenes without a
        # map would train the model on empty rasters
        raise AV2FormatError(f"{path}: the map holds no lane_segments (every AV2 log map has lanes)")
    lanes = {}
    for key, ls in raw["lane_segments"].items():
        where = f"{path}: lane_segments[{key}]"
        for field in ("id", "left_lane_boundary", "right_lane_boundary"):
            if field not in ls:
                raise AV2FormatError(f"{where}: missing '{field}'")
        left, right = _xy(ls["left_lane_boundary"], where), _xy(ls["right_lane_boundary"], where)
        if "centerline" in ls:
            centre = _xy(ls["centerline"], where)
        else:   # the Sensor, Lidar and TbV maps store none: computed as av2 computes it
            try:
                centre = centerline_from_boundaries(left, right)
            except ValueError as e:
                raise AV2FormatError(f"{where}: no centerline and {e}") from e
        lanes[int(ls["id"])] = LaneSegment(
            id=int(ls["id"]), centerline=centre, left_boundary=left, right_boundary=right,
            successors=tuple(int(s) for s in ls.get("successors") or ()),
            predecessors=tuple(int(s) for s in ls.get("predecessors") or ()),
            is_intersection=bool(ls.get("is_intersection", False)))
    drivable = [_xy(a["area_boundary"], f"{path}: drivable_areas") for a in raw["drivable_areas"].values()]
    # A crossing is two parallel edges; the polygon runs along one and back along the other.
    crosswalks = [np.concatenate([_xy(c["edge1"], f"{path}: pedestrian_crossings"),
                                  _xy(c["edge2"], f"{path}: pedestrian_crossings")[::-1]])
                  for c in raw["pedestrian_crossings"].values()]
    return VectorMap(lanes, drivable, crosswalks)


def load_tracks(path: Path) -> tuple[Tracks, int | None, int, dict[int, int]]:
    """Tracks of one scenario parquet, the focal track index, the number of steps present and the
    duplicated rows ({track row: rows beyond the first of a (track_id, timestep)}: validation refuses
    the scene or drops those tracks, counted; which row is true cannot be told)."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path, columns=COLUMNS)
    except Exception as e:  # pyarrow raises several types for missing / corrupt files
        raise AV2FormatError(f"{path}: cannot read AV2 scenario parquet ({e})") from e
    col = {c: table.column(c).to_numpy(zero_copy_only=False) for c in COLUMNS}
    ids, inverse = np.unique(col["track_id"].astype(str), return_inverse=True)
    step = col["timestep"].astype(int)
    if step.min(initial=0) < 0 or step.max(initial=0) >= NUM_STEPS:
        raise AV2FormatError(f"{path}: timestep outside [0, {NUM_STEPS})")
    n = len(ids)
    cell, counts = np.unique(inverse * NUM_STEPS + step, return_counts=True)
    duplicates = {}                     # track row -> rows beyond the first at one of its steps
    for c, k in zip(cell[counts > 1], counts[counts > 1]):
        duplicates[int(c // NUM_STEPS)] = duplicates.get(int(c // NUM_STEPS), 0) + int(k) - 1
    pos = np.full((n, NUM_STEPS, 2), np.nan)
    vel = np.full((n, NUM_STEPS, 2), np.nan)
    head = np.full((n, NUM_STEPS), np.nan)
    valid = np.zeros((n, NUM_STEPS), bool)
    pos[inverse, step] = np.stack([col["position_x"], col["position_y"]], 1)
    vel[inverse, step] = np.stack([col["velocity_x"], col["velocity_y"]], 1)
    head[inverse, step] = col["heading"]
    valid[inverse, step] = True    # a row present is a valid step: its numbers go to validation as they are
    types, category = [OTHER] * n, np.zeros(n, int)
    types_raw, cat_raw = col["object_type"].astype(str), col["object_category"].astype(int)
    for row in range(len(step)):  # one value per track; the last row wins
        types[inverse[row]] = TYPE_MAP.get(types_raw[row], OTHER)
        category[inverse[row]] = cat_raw[row]
    size = np.array([BOX_SIZE_M[t] for t in types], dtype=np.float64).reshape(n, 2)
    focal_id = str(col["focal_track_id"][0]) if len(step) else None
    focal = int(np.searchsorted(ids, focal_id)) if focal_id in set(ids) else None
    steps_present = int(step.max(initial=-1)) + 1
    tracks = Tracks(ids=[str(i) for i in ids], object_type=types, position=pos, heading=head, valid=valid,
                    size=size, category=category, velocity=vel)
    return tracks, focal, steps_present, duplicates


class AV2Source(SceneSource):
    """Scenarios found under ``root`` (official split folders or a flat folder of scenarios).

    Args:
        root: dataset folder.
        splits: which official split folders to read (ignored for a flat folder).
    """

    name = "av2"
    dt = 0.1
    track_fields = {"position": "position_x/position_y", "heading": "heading", "velocity": "velocity_x/velocity_y",
                    "rows": "track_id/timestep"}

    def __init__(self, root: str, splits=("train", "val", "test")):
        self.root = Path(root).expanduser()
        if not self.root.is_dir():
            raise FileNotFoundError(f"data.source.root: AV2 folder '{self.root}' does not exist")
        self._dirs: dict[str, tuple[Path, str | None]] = {}
        self._skipped: dict[str, str] = {}
        official = [s for s in splits if (self.root / s).is_dir()]
        bases = [(self.root / s, s) for s in official] or [(self.root, None)]
        for base, split in bases:
            for d in sorted(p for p in base.iterdir() if p.is_dir() and not p.name.startswith(".")):
                missing = [f for f in (f"scenario_{d.name}.parquet", f"log_map_archive_{d.name}.json")
                           if not (d / f).is_file()]
                if not missing:
                    self._dirs[d.name] = (d, split)
                else:
                    self._skipped[d.name] = f"{d}: no {' and no '.join(missing)}"
        if not self._dirs:
            raise FileNotFoundError(
                f"data.source.root: no AV2 scenarios under '{self.root}' (expected <split>/<id>/scenario_<id>.parquet "
                f"or <id>/scenario_<id>.parquet)")

    def scene_ids(self) -> list[str]:
        return sorted(self._dirs)

    def skipped(self) -> dict[str, str]:
        return dict(self._skipped)

    def official_split(self, scene_id: str) -> str | None:
        return self._dirs[scene_id][1]

    def load(self, scene_id: str) -> Scene:
        d, split = self._dirs[scene_id]
        tracks, focal, steps_present, duplicates = load_tracks(d / f"scenario_{scene_id}.parquet")
        vmap = load_map(d / f"log_map_archive_{scene_id}.json")
        return Scene(id=scene_id, source=self.name, dt=self.dt, map=vmap, tracks=tracks, focal_track=focal,
                     current_step=OBSERVED_STEPS - 1,
                     meta={"official_split": split, "has_future": steps_present > OBSERVED_STEPS,
                           "duplicate_rows": duplicates})
