"""The one scene type every data source produces.

World frame: metres, x/y as given by the source, headings in radians counter-clockwise
from +x. Time: a fixed step ``dt`` (0.1 s, 10 Hz) indexed ``0 … T-1``. Nothing
downstream of a source knows which source a scene came from.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

# Object types shared by all sources. Sources map their own labels onto these.
VEHICLE, BUS, PEDESTRIAN, CYCLIST, MOTORCYCLIST, OTHER = (
    "vehicle", "bus", "pedestrian", "cyclist", "motorcyclist", "other")
OBJECT_TYPES = (VEHICLE, BUS, PEDESTRIAN, CYCLIST, MOTORCYCLIST, OTHER)

# Maneuver classes, in the order of every (…, 3) maneuver array (labels, probabilities, slices).
LEFT, STRAIGHT, RIGHT = 0, 1, 2
MANEUVER_NAMES = ("left", "straight", "right")


@dataclass(frozen=True)
class LaneSegment:
    """One lane segment of the vector map.

    centerline, left_boundary, right_boundary: (P, 2) world-frame polylines, in driving
    direction. successors / predecessors: ids of connected segments.
    """

    id: int
    centerline: np.ndarray
    left_boundary: np.ndarray
    right_boundary: np.ndarray
    successors: tuple[int, ...] = ()
    predecessors: tuple[int, ...] = ()
    is_intersection: bool = False


@dataclass(frozen=True)
class VectorMap:
    """Lane graph plus area polygons, all (P, 2) world-frame arrays.

    road_edges, road_lines: (P, 2) polylines where the source has them (WOMD, ScenarioNet, INTERACTION);
    stop_signs: (K, 2) positions; keepout_areas: (P, 2) polygons where no vehicle may drive (INTERACTION's
    lanelet2 ``keepout`` areas). Kept for users of the Scene; the paper's raster draws none of them.
    """

    lanes: dict[int, LaneSegment]
    drivable_areas: list[np.ndarray]
    crosswalks: list[np.ndarray]
    road_edges: list[np.ndarray] = field(default_factory=list)
    road_lines: list[np.ndarray] = field(default_factory=list)
    stop_signs: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    keepout_areas: list[np.ndarray] = field(default_factory=list)


# Traffic-light states, per controlled lane and step (TrafficLights.state).
LIGHT_UNKNOWN, LIGHT_STOP, LIGHT_CAUTION, LIGHT_GO = 0, 1, 2, 3
LIGHT_NAMES = ("unknown", "stop", "caution", "go")


@dataclass(frozen=True)
class TrafficLights:
    """Traffic-light states over the scene: ``lane_ids`` (L,) the lanes the signals control (ids of
    ``VectorMap.lanes``), ``state`` (T, L) int8 ``LIGHT_*`` codes (red = stop, yellow = caution,
    green = go; arrows and flashing lights map to the same three; a signal not reported at a step
    is unknown)."""

    lane_ids: np.ndarray
    state: np.ndarray


@dataclass
class Tracks:
    """N tracks over T timesteps, as a tracker outputs them.

    position: (N, T, 2) box centroid, world frame, metres.
    heading:  (N, T) radians CCW from +x.
    velocity: (N, T, 2) world-frame m/s, or None when the source has none.
    valid:    (N, T) bool; values where ``valid`` is False are undefined (NaN).
    size:     (N, 2) box length, width in metres (rigid per track).
    object_type: N strings from ``OBJECT_TYPES``.
    category: (N,) int, the source's scoring category (AV2: 0 fragment … 3 focal;
              synthetic: 2 for every actor).
    """

    ids: list[str]
    object_type: list[str]
    position: np.ndarray
    heading: np.ndarray
    valid: np.ndarray
    size: np.ndarray
    category: np.ndarray
    velocity: np.ndarray | None = None

    def __post_init__(self) -> None:
        n, t = self.valid.shape
        expect = {"position": (n, t, 2), "heading": (n, t), "size": (n, 2), "category": (n,)}
        if self.velocity is not None:
            expect["velocity"] = (n, t, 2)
        for name, shape in expect.items():
            got = getattr(self, name).shape
            if got != shape:
                raise ValueError(f"Tracks.{name}: expected shape {shape}, got {got}")
        if len(self.ids) != n or len(self.object_type) != n:
            raise ValueError(f"Tracks: {len(self.ids)} ids / {len(self.object_type)} types for {n} tracks")

    @property
    def num_tracks(self) -> int:
        return self.valid.shape[0]

    @property
    def num_steps(self) -> int:
        return self.valid.shape[1]


@dataclass
class Scene:
    """One scenario: a map and the tracks in it.

    current_step: last observed step for sources with a fixed observation window (AV2:
        49); None when every step may serve as "now" (synthetic world).
    maneuver_probs: (N, T, 3) float32, the generator's true probabilities of each actor's
        upcoming maneuver in (left, straight, right) order; None for real data.
    in_junction: (N, T) bool, the true position is inside an intersection (on a connector
        lane); None for real data.
    traffic_lights: per-step signal states of the lanes they control, where the source has them
        (WOMD ``dynamic_map_states``); None otherwise.
    """

    id: str
    source: str
    dt: float
    map: VectorMap
    tracks: Tracks
    focal_track: int | None = None
    current_step: int | None = None
    maneuver_probs: np.ndarray | None = None
    in_junction: np.ndarray | None = None
    traffic_lights: TrafficLights | None = None
    meta: dict = field(default_factory=dict)
