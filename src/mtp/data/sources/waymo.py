"""Waymo Open Motion Dataset reader: native ``Scenario`` protos in TFRecord files, without TensorFlow.

Layout: ``<root>/{training,validation,testing}/*.tfrecord*`` (also under ``<root>/scenario/``), or a
folder of such files, or one file. Each record is one ``waymo.open_dataset.Scenario``
(:mod:`~mtp.data.sources.womd_schema`), framed and CRC-checked by :mod:`~mtp.data.sources.tfrecord`.
Scene ids are ``<file name>@<record index>`` (cheap to list: a WOMD file holds ~500 scenarios); the
WOMD ``scenario_id`` is in ``Scene.meta``.

To the :class:`~mtp.data.scene.Scene` contract:

- 91 steps at 10 Hz; ``current_time_index`` (10) is "now": 1.1 s of history including now and 8 s of
  future. Samples take what the config asks for: ``data.samples.history_steps`` (10) before now and
  the run's horizon (H = 60 by default, i.e. 6 of the 8 s).
- Tracks: box centre, heading, velocity and validity per step; one rigid box per track (the median of
  its valid lengths and widths); ``object_type`` 1 vehicle, 2 pedestrian, 3 cyclist, else other.
  ``tracks_to_predict`` are the scored actors (``category`` 2, the rest 1); ``sdc_track_index`` the
  ego (``meta["ego_track"]``); there is no single focal track.
- Map: lanes with centre lines, successors (``exit_lanes``) and predecessors (``entry_lanes``); a lane
  without boundaries that both enters and exits is marked ``is_intersection``. WOMD stores no lane
  boundary polylines and no drivable-area polygon: a lane's boundaries are its centre line offset by
  ``LANE_HALF_WIDTH_M``, and the drivable area is the union of those corridors over the road lanes
  (not bike lanes) plus the driveways. Road edges, road lines, crosswalks and stop signs are kept.
- ``dynamic_map_states`` become :class:`~mtp.data.scene.TrafficLights` (red / yellow / green per
  controlled lane and step).
"""
from __future__ import annotations

import logging
from functools import lru_cache
from pathlib import Path

import numpy as np

from mtp.data.scene import (CYCLIST, LIGHT_CAUTION, LIGHT_GO, LIGHT_STOP, OTHER, PEDESTRIAN, VEHICLE, LaneSegment,
                            Scene, TrafficLights, Tracks, VectorMap)
from mtp.data.sources import womd_schema as W
from mtp.data.sources.base import SceneSource, duplicate_rows
from mtp.data.sources.tfrecord import TFRecordError, read_record, record_offsets
from mtp.geometry import lane_sides

log = logging.getLogger(__name__)

SPLIT_DIRS = {"training": "train", "validation": "val", "testing": "test"}
TYPE_MAP = {W.TYPE_VEHICLE: VEHICLE, W.TYPE_PEDESTRIAN: PEDESTRIAN, W.TYPE_CYCLIST: CYCLIST}
LANE_HALF_WIDTH_M = 1.8
LIGHTS = {**{s: LIGHT_STOP for s in W.LANE_STATE_STOP}, **{s: LIGHT_CAUTION for s in W.LANE_STATE_CAUTION},
          **{s: LIGHT_GO for s in W.LANE_STATE_GO}}


class WaymoFormatError(ValueError):
    pass


@lru_cache(maxsize=64)
def _offsets(path: str) -> tuple:
    return tuple(record_offsets(Path(path)))


def _xy(points) -> np.ndarray:
    return np.array([(p.x, p.y) for p in points], np.float64).reshape(-1, 2)


def parse_scenario(data: bytes, where: str):
    """The Scenario message of one record's bytes; a record of another format is a one-line error."""
    msg = W.scenario_class()()
    try:
        msg.ParseFromString(data)
    except Exception as e:  # protobuf's DecodeError
        raise WaymoFormatError(f"{where}: not a WOMD Scenario proto ({e}); this reader takes the Scenario "
                               "format (the tf.Example format is not supported)") from e
    if not msg.scenario_id or not msg.timestamps_seconds or not msg.tracks:
        raise WaymoFormatError(f"{where}: not a WOMD Scenario proto (no scenario_id, timestamps or tracks)")
    return msg


def scenario_tracks(msg, where: str) -> Tracks:
    T = len(msg.timestamps_seconds)
    n = len(msg.tracks)
    rows = np.zeros((n, T, 8))
    for i, track in enumerate(msg.tracks):
        if len(track.states) != T:
            raise WaymoFormatError(f"{where}: track {track.id} has {len(track.states)} states for {T} timestamps")
        rows[i] = [(s.center_x, s.center_y, s.heading, s.velocity_x, s.velocity_y, s.length, s.width, s.valid)
                   for s in track.states]
    valid = rows[..., 7] > 0.5     # the state's own flag: its numbers go to validation as they are
    pos = np.where(valid[..., None], rows[..., :2], np.nan)
    head = np.where(valid, rows[..., 2], np.nan)
    vel = np.where(valid[..., None], rows[..., 3:5], np.nan)
    size = np.zeros((n, 2))
    for i in range(n):
        v = valid[i]
        size[i] = np.median(rows[i, v, 5:7], axis=0) if v.any() else (1.0, 1.0)
    category = np.ones(n, int)
    for req in msg.tracks_to_predict:
        if not 0 <= req.track_index < n:
            raise WaymoFormatError(f"{where}: tracks_to_predict index {req.track_index} outside 0..{n - 1}")
        category[req.track_index] = 2
    return Tracks(ids=[str(t.id) for t in msg.tracks], object_type=[TYPE_MAP.get(t.object_type, OTHER)
                                                                    for t in msg.tracks],
                  position=pos, heading=head, valid=valid, size=size, category=category, velocity=vel)


def scenario_map(msg) -> VectorMap:
    lanes, corridors, crosswalks, edges, lines, stops = {}, [], [], [], [], []
    for f in msg.map_features:
        if f.HasField("lane"):
            ln = f.lane
            c = _xy(ln.polyline)
            if len(c) < 2:
                continue
            left, right = lane_sides(c, LANE_HALF_WIDTH_M)
            junction = not ln.left_boundaries and not ln.right_boundaries and bool(ln.entry_lanes) and bool(
                ln.exit_lanes)
            lanes[int(f.id)] = LaneSegment(int(f.id), c, left, right, tuple(int(x) for x in ln.exit_lanes),
                                           tuple(int(x) for x in ln.entry_lanes), junction)
            if ln.type != W.LANE_TYPE_BIKE:
                corridors.append(np.concatenate([left, right[::-1]]))
        elif f.HasField("crosswalk"):
            crosswalks.append(_xy(f.crosswalk.polygon))
        elif f.HasField("driveway"):
            corridors.append(_xy(f.driveway.polygon))
        elif f.HasField("road_edge"):
            edges.append(_xy(f.road_edge.polyline))
        elif f.HasField("road_line"):
            lines.append(_xy(f.road_line.polyline))
        elif f.HasField("stop_sign"):
            stops.append((f.stop_sign.position.x, f.stop_sign.position.y))
    return VectorMap(lanes, [p for p in corridors if len(p) >= 3], [p for p in crosswalks if len(p) >= 3],
                     road_edges=edges, road_lines=lines, stop_signs=np.array(stops, np.float64).reshape(-1, 2))


def scenario_lights(msg, T: int) -> TrafficLights | None:
    lanes = sorted({int(s.lane) for d in msg.dynamic_map_states for s in d.lane_states})
    if not lanes:
        return None
    col = {lid: k for k, lid in enumerate(lanes)}
    state = np.zeros((T, len(lanes)), np.int8)
    for t, d in enumerate(msg.dynamic_map_states[:T]):
        for s in d.lane_states:
            state[t, col[int(s.lane)]] = LIGHTS.get(int(s.state), 0)
    return TrafficLights(np.array(lanes, np.int64), state)


def scenario_to_scene(msg, scene_id: str, where: str, split: str | None = None) -> Scene:
    ts = np.asarray(msg.timestamps_seconds, np.float64)
    dt = float(np.median(np.diff(ts))) if len(ts) > 1 else 0.1
    if abs(dt - 0.1) > 0.01:
        raise WaymoFormatError(f"{where}: timestamps_seconds step {dt:.3f} s, expected 0.1 s (10 Hz)")
    tracks = scenario_tracks(msg, where)
    T = tracks.num_steps
    now = int(msg.current_time_index)
    if not 0 <= now < T:
        raise WaymoFormatError(f"{where}: current_time_index {now} outside 0..{T - 1}")
    vmap = scenario_map(msg)
    if not vmap.lanes:
        raise WaymoFormatError(f"{where}: scenario {msg.scenario_id} has no lanes in its map")
    scored = np.flatnonzero(tracks.category >= 2)
    has_future = bool(tracks.valid[:, now + 1:].any()) if now + 1 < T else False
    sdc = int(msg.sdc_track_index) if msg.HasField("sdc_track_index") else None
    return Scene(id=scene_id, source="waymo", dt=0.1, map=vmap, tracks=tracks, focal_track=None, current_step=now,
                 traffic_lights=scenario_lights(msg, T),
                 meta={"scenario_id": msg.scenario_id, "official_split": split, "has_future": has_future,
                       "ego_track": sdc, "scored_tracks": [tracks.ids[i] for i in scored],
                       "objects_of_interest": [str(i) for i in msg.objects_of_interest],
                       "duplicate_rows": duplicate_rows(tracks.ids, T)})


class WaymoSource(SceneSource):
    """WOMD Scenario records under ``root`` (split folders, a folder of TFRecord files, or one file).

    Args:
        root: dataset folder or file.
        splits: which official split folders to read (``training``, ``validation``, ``testing``).
    """

    name = "waymo"
    dt = 0.1
    track_fields = {"position": "states.center_x/center_y", "heading": "states.heading",
                    "velocity": "states.velocity_x/velocity_y", "size": "states.length/width", "rows": "tracks[].id"}

    def __init__(self, root: str, splits=("training", "validation", "testing")):
        self.root = Path(root).expanduser()
        if not self.root.exists():
            raise FileNotFoundError(f"data.source.root: WOMD path '{self.root}' does not exist")
        base = self.root / "scenario" if (self.root / "scenario").is_dir() else self.root
        found: list[tuple[Path, str | None]] = []
        if base.is_file():
            found = [(base, None)]
        else:
            official = [s for s in splits if (base / s).is_dir()]
            folders = [(base / s, SPLIT_DIRS.get(s, s)) for s in official] or [(base, None)]
            for folder, split in folders:
                found += [(p, split) for p in sorted(folder.glob("*.tfrecord*")) if p.is_file()]
        if not found:
            raise FileNotFoundError(f"data.source.root: no WOMD TFRecord files under '{self.root}' (expected "
                                    "<root>/{training,validation,testing}/*.tfrecord* or a folder of them)")
        self._files: dict[str, tuple[str, str | None]] = {}
        self._ids: list[str] = []
        self._skipped: dict[str, str] = {}
        for path, split in found:
            try:
                count = len(_offsets(str(path)))
            except TFRecordError as e:
                self._skipped[path.name] = str(e)
                continue
            self._files[path.name] = (str(path), split)
            self._ids += [f"{path.name}@{i}" for i in range(count)]
        if not self._ids:
            first = next(iter(self._skipped.values()), "the files hold no records")
            raise FileNotFoundError(f"data.source.root: no readable WOMD scenario under '{self.root}' ({first})")

    def scene_ids(self) -> list[str]:
        return sorted(self._ids)

    def skipped(self) -> dict[str, str]:
        return dict(self._skipped)

    def official_split(self, scene_id: str) -> str | None:
        return self._files[scene_id.rsplit("@", 1)[0]][1]

    def load(self, scene_id: str) -> Scene:
        name, _, index = scene_id.rpartition("@")
        if name not in self._files or not index.isdigit():
            raise KeyError(f"waymo: no scene '{scene_id}'")
        path, split = self._files[name]
        offsets = _offsets(path)
        i = int(index)
        if i >= len(offsets):
            raise KeyError(f"waymo: no scene '{scene_id}' ({name} has {len(offsets)} records)")
        where = f"{path}: record {i}"
        data = read_record(Path(path), *offsets[i], index=i)
        return scenario_to_scene(parse_scenario(data, where), scene_id, where, split)
