"""ScenarioNet scenario descriptions: nuScenes (and every dataset ScenarioNet converts: Waymo, AV2,
nuPlan, Lyft) as one pickled dict per scenario, read through a restricted unpickler
(:mod:`~mtp.data.sources.safe_pickle`: NumPy arrays and plain containers only, nothing run).

Layout: ``<root>/*.pkl``, or ScenarioNet's dataset folders (``dataset_summary.pkl`` beside the
scenario files, in sub-folders): every ``*.pkl`` under ``root`` except ScenarioNet's summary and
mapping files. Scene id: the file name without ``.pkl``.

To the :class:`~mtp.data.scene.Scene` contract:

- Steps at ``metadata.sample_rate`` (0.1 s). No fixed "now" unless the file names one
  (``metadata.current_time_index``): every step may be "now", as in the built-in world.
- nuScenes annotates at 2 Hz; ScenarioNet's 10 Hz tracks are linear interpolations between the
  keyframes (accelerations and heading rates are piecewise constant): a warning says so once.
- Tracks: ``VEHICLE``, ``PEDESTRIAN``, ``CYCLIST``; cones, barriers and the rest are ``other``. One
  rigid box per track (the median valid length and width). ``metadata.sdc_id`` is the ego
  (``meta["ego_track"]``, category 1); the others are scored (category 2) unless the file lists
  ``tracks_to_predict``.
- Map: ``LANE_*`` features give lanes (centre line; boundaries as the centre line offset by
  ``LANE_HALF_WIDTH_M``; successors from ``exit_lanes`` where the converter kept them — nuScenes files
  have none, so lane following refuses them); the lane polygons are the drivable area (their union
  is traced by the rasterizer); ``ROAD_LINE_*`` / ``ROAD_EDGE_*`` polylines, ``CROSSWALK`` polygons
  and ``STOP_SIGN`` positions where present. Frame: the dataset's global map frame (right-handed;
  Singapore's left-hand traffic stays on the left).
- ``metadata.coordinate``: ScenarioNet's nuScenes and nuPlan converters write ``"right-handed"``,
  its Waymo and Argoverse 2 converters MetaDrive's ``COORDINATE_WAYMO`` (``"waymo"``): the source's
  own right-handed frame, as WOMD writes it, unflipped (MetaDrive's loader flipped y only for its
  old left-handed ``"metadrive"`` frame, and since raises "all coordinates is right-handed now").
  Measured on ScenarioNet's own Waymo test file: heading = atan2(v_y, v_x) within 0.011 rad, and
  the lanes of the opposite direction lie to the left of moving vehicles in 5,247 of 5,247 cases —
  right-hand traffic in a right-handed frame, as in the US. Both are read as they are; any other
  value (``"metadrive"``, whose handedness changed between MetaDrive versions) is refused.
- Map features of types we do not draw (``DRIVEWAY``, ``SPEED_BUMP``, ``UNKNOWN`` and any other)
  and lanes or lines of fewer than two points are left out and counted per scene under
  ``dropped_elements["map_features"]`` (``"<TYPE>: not used"``, ``"<TYPE>: fewer than 2 points"``).
- Two tracks whose keys name the same id (``1`` and ``"1"``) are duplicates: the scene is refused,
  or with ``data.validation.on_error=drop`` both tracks are, counted (:mod:`mtp.data.validate`).
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from mtp.data.scene import (CYCLIST, LIGHT_CAUTION, LIGHT_GO, LIGHT_STOP, OTHER, PEDESTRIAN, VEHICLE, LaneSegment,
                            Scene, TrafficLights, Tracks, VectorMap)
from mtp.data.sources.base import SceneSource, duplicate_rows
from mtp.data.sources.safe_pickle import load_data_pickle
from mtp.geometry import lane_sides

log = logging.getLogger(__name__)

TYPE_MAP = {"VEHICLE": VEHICLE, "PEDESTRIAN": PEDESTRIAN, "CYCLIST": CYCLIST}
COORDINATES = ("right-handed", "waymo")     # both the source's own right-handed frame (module docstring)
LANE_HALF_WIDTH_M = 1.8
NOT_SCENARIOS = {"dataset_summary.pkl", "dataset_mapping.pkl"}
_WARNED: set[str] = set()


class ScenarioNetFormatError(ValueError):
    pass


def _arr(x, where: str, ndim: int | None = None) -> np.ndarray:
    a = np.asarray(x)
    if not np.issubdtype(a.dtype, np.number) and a.dtype != bool:
        raise ScenarioNetFormatError(f"{where}: expected a numeric array, got {a.dtype}")
    if ndim is not None and a.ndim != ndim:
        raise ScenarioNetFormatError(f"{where}: expected {ndim} dimensions, got shape {a.shape}")
    return a


def scenario_tracks(d: dict, where: str) -> tuple[Tracks, int | None]:
    raw = d["tracks"]
    if not isinstance(raw, dict) or not raw:
        raise ScenarioNetFormatError(f"{where}: 'tracks' is empty or not a dict")
    ids = sorted(raw, key=str)
    T = int(d.get("length") or len(next(iter(raw.values()))["state"]["valid"]))
    n = len(ids)
    pos, vel = np.full((n, T, 2), np.nan), np.full((n, T, 2), np.nan)
    head, valid, size = np.full((n, T), np.nan), np.zeros((n, T), bool), np.ones((n, 2))
    types = []
    for i, tid in enumerate(ids):
        tr, w = raw[tid], f"{where}: tracks[{tid}]"
        try:
            st = tr["state"]
            v = _arr(st["valid"], w + ".valid").astype(bool).reshape(-1)
            p = _arr(st["position"], w + ".position", 2)[:, :2]
            h = _arr(st["heading"], w + ".heading").reshape(-1)
            vv = _arr(st["velocity"], w + ".velocity", 2)[:, :2] if "velocity" in st else np.full((len(v), 2), np.nan)
            ln, wd = _arr(st["length"], w + ".length").reshape(-1), _arr(st["width"], w + ".width").reshape(-1)
        except (KeyError, TypeError) as e:
            raise ScenarioNetFormatError(f"{w}: missing or malformed state field ({e})") from e
        if not len(v) == len(p) == len(h) == T:
            raise ScenarioNetFormatError(f"{w}: {len(v)} states for a scenario of {T} steps")
        ok = v     # the state's own flag: its numbers go to validation as they are
        valid[i], pos[i][ok], head[i][ok], vel[i][ok] = ok, p[ok], h[ok], vv[ok]
        if ok.any():
            size[i] = np.median(ln[ok]), np.median(wd[ok])
        types.append(TYPE_MAP.get(str(tr.get("type", "")), OTHER))
    meta = d.get("metadata") or {}
    sdc = str(meta.get("sdc_id")) if meta.get("sdc_id") is not None else None
    ego = ids.index(sdc) if sdc in ids else None
    category = np.full(n, 2)
    predict = meta.get("tracks_to_predict")
    if predict:
        category[:] = 1
        category[[ids.index(k) for k in predict if k in ids]] = 2
    if ego is not None:
        category[ego] = 1
    return Tracks(ids=[str(i) for i in ids], object_type=types, position=pos, heading=head, valid=valid,
                  size=size, category=category, velocity=vel), ego


def scenario_map(d: dict, where: str) -> VectorMap:
    lanes, areas, crosswalks, edges, lines, stops = {}, [], [], [], [], []
    numeric, left_out = {}, {}

    def leave_out(kind: str, why: str):
        left_out[f"{kind}: {why}"] = left_out.get(f"{kind}: {why}", 0) + 1

    for key, f in (d.get("map_features") or {}).items():
        kind = str(f.get("type", ""))
        w = f"{where}: map_features[{key}]"
        if kind.startswith("LANE"):
            c = _arr(f.get("polyline", []), w + ".polyline")
            if c.ndim != 2 or len(c) < 2:
                leave_out(kind, "fewer than 2 points")
                continue
            c = c[:, :2].astype(np.float64)
            lid = numeric.setdefault(str(key), len(numeric))
            lanes[lid] = (c, f)
            poly = f.get("polygon")
            if poly is not None and len(poly) >= 3:
                areas.append(_arr(poly, w + ".polygon", 2)[:, :2].astype(np.float64))
            else:
                left, right = lane_sides(c, LANE_HALF_WIDTH_M)
                areas.append(np.concatenate([left, right[::-1]]))
        elif kind == "CROSSWALK" and f.get("polygon") is not None:
            poly = _arr(f["polygon"], w + ".polygon", 2)[:, :2].astype(np.float64)
            crosswalks.append(poly) if len(poly) >= 3 else leave_out(kind, "fewer than 3 points")
        elif kind.startswith(("ROAD_LINE", "ROAD_EDGE")) and f.get("polyline") is not None:
            line = _arr(f["polyline"], w + ".polyline", 2)[:, :2].astype(np.float64)
            if len(line) < 2:
                leave_out(kind, "fewer than 2 points")
            else:
                (lines if kind.startswith("ROAD_LINE") else edges).append(line)
        elif kind == "STOP_SIGN" and f.get("position") is not None:
            stops.append(_arr(f["position"], w + ".position").reshape(-1)[:2])
        else:       # DRIVEWAY, SPEED_BUMP, UNKNOWN, a feature without its geometry, ...
            leave_out(kind or "no type", "not used")
    segs = {}
    for key, lid in numeric.items():
        c, f = lanes[lid]
        succ = tuple(numeric[str(s)] for s in (f.get("exit_lanes") or ()) if str(s) in numeric)
        pred = tuple(numeric[str(s)] for s in (f.get("entry_lanes") or ()) if str(s) in numeric)
        segs[lid] = LaneSegment(lid, c, *lane_sides(c, LANE_HALF_WIDTH_M), succ, pred)
    return VectorMap(segs, [a for a in areas if len(a) >= 3], crosswalks, road_edges=edges, road_lines=lines,
                     stop_signs=np.array(stops, np.float64).reshape(-1, 2)), numeric, left_out


def scenario_lights(d: dict, numeric: dict, T: int) -> TrafficLights | None:
    states = d.get("dynamic_map_states") or {}
    lanes, cols = [], []
    for key, s in states.items():
        lane = str(s.get("lane", key)) if isinstance(s, dict) else str(key)
        seq = ((s.get("state") or {}).get("object_state") if isinstance(s, dict) else None) or []
        if lane not in numeric or not len(seq):
            continue
        code = [LIGHT_STOP if "STOP" in str(x) else LIGHT_CAUTION if "CAUTION" in str(x) else
                LIGHT_GO if "GO" in str(x) else 0 for x in list(seq)[:T]]
        lanes.append(numeric[lane])
        cols.append(np.pad(np.array(code, np.int8), (0, T - len(code))))
    if not lanes:
        return None
    return TrafficLights(np.array(lanes, np.int64), np.stack(cols, axis=1))


def to_scene(d: dict, scene_id: str, where: str) -> Scene:
    if not isinstance(d, dict) or not {"tracks", "map_features", "metadata"} <= set(d):
        raise ScenarioNetFormatError(f"{where}: not a ScenarioNet scenario (a dict with tracks, map_features and "
                                     "metadata)")
    meta = d["metadata"] or {}
    rate = float(meta.get("sample_rate", 0.1))
    if abs(rate - 0.1) > 1e-3:
        raise ScenarioNetFormatError(f"{where}: metadata.sample_rate {rate} s, expected 0.1 s (10 Hz)")
    if str(meta.get("coordinate", "right-handed")) not in COORDINATES:
        raise ScenarioNetFormatError(f"{where}: metadata.coordinate {meta.get('coordinate')!r}, expected one of "
                                     f"{', '.join(COORDINATES)} (ScenarioNet's converters' right-handed frames)")
    dataset = str(meta.get("dataset", "unknown"))
    if dataset == "nuscenes" and dataset not in _WARNED:
        _WARNED.add(dataset)
        log.warning("scenarionet: nuScenes annotations are 2 Hz; ScenarioNet's 10 Hz tracks interpolate them "
                    "linearly, so accelerations and heading rates are piecewise constant")
    tracks, ego = scenario_tracks(d, where)
    vmap, numeric, left_out = scenario_map(d, where)
    if not vmap.lanes:
        raise ScenarioNetFormatError(f"{where}: the scenario's map has no lanes")
    now = meta.get("current_time_index")
    return Scene(id=scene_id, source="scenarionet", dt=0.1, map=vmap, tracks=tracks, focal_track=None,
                 current_step=None if now is None else int(now), traffic_lights=scenario_lights(d, numeric,
                                                                                                tracks.num_steps),
                 meta={"dataset": dataset, "scenario_id": str(meta.get("scenario_id", scene_id)),
                       "map": str(meta.get("map", "")), "ego_track": ego, "has_future": True,
                       "lane_connectivity": any(ln.successors for ln in vmap.lanes.values()),
                       "coordinate": str(meta.get("coordinate", "right-handed")),
                       "duplicate_rows": duplicate_rows(tracks.ids, tracks.num_steps),
                       "reader_dropped": {"map_features": left_out} if left_out else {}})


class ScenarioNetSource(SceneSource):
    """Every ScenarioNet scenario pickle under ``root`` (see the module docstring)."""

    name = "scenarionet"
    dt = 0.1
    track_fields = {"position": "state.position", "heading": "state.heading", "velocity": "state.velocity",
                    "size": "state.length/width", "rows": "tracks.<id>"}

    def __init__(self, root: str):
        self.root = Path(root).expanduser()
        if not self.root.exists():
            raise FileNotFoundError(f"data.source.root: ScenarioNet folder '{self.root}' does not exist")
        files = [self.root] if self.root.is_file() else sorted(
            p for p in self.root.rglob("*.pkl") if p.is_file() and p.name not in NOT_SCENARIOS)
        if not files:
            raise FileNotFoundError(f"data.source.root: no ScenarioNet scenario pickles under '{self.root}' "
                                    "(expected <root>/*.pkl or ScenarioNet's dataset folders)")
        self._files = {p.stem: str(p) for p in files}
        if len(self._files) != len(files):
            raise ValueError(f"data.source.root: two scenario files under '{self.root}' share a name")

    def scene_ids(self) -> list[str]:
        return sorted(self._files)

    def load(self, scene_id: str) -> Scene:
        path = self._files[scene_id]
        return to_scene(load_data_pickle(path), scene_id, path)
