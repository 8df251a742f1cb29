"""Candidate lanes for lane-following (LF) prediction: which lane paths an actor may follow.

1. **Association**: lane segments whose centerline passes within ``max_offset_m`` (2.5 m) of the
   actor's position and whose direction there is within ``max_angle_deg`` (35°) of its heading.
2. **Expansion**: from the nearest centerline point, each associated lane is followed forward along
   its successors until the path covers the distance the actor can drive over the horizon —
   ``horizon_s · max(speed, min_speed_mps) · length_factor + margin_m`` — or the map ends; every
   branch gives one candidate path (a polyline in the world frame).
3. **Scoring**: a candidate's score is its starting lane's association score,
   ``exp(−½ (offset / 1 m)²) · exp(−½ (angle / 15°)²)``, shared equally by the branches of that lane;
   candidates scoring below ``min_relative_score`` (0.05) of the best are dropped and at most
   ``max_candidates`` (6) are kept. Scores are normalised to probabilities.

All geometry in the world frame, metres, radians.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mtp.data.scene import VectorMap
from mtp.geometry import polyline_length, wrap_angle


@dataclass(frozen=True)
class LaneConfig:
    max_offset_m: float = 2.5
    max_angle_deg: float = 35.0
    offset_scale_m: float = 1.0
    angle_scale_deg: float = 15.0
    min_speed_mps: float = 5.0
    length_factor: float = 1.2
    margin_m: float = 5.0
    horizon_s: float = 6.0
    max_candidates: int = 6
    min_relative_score: float = 0.05
    max_depth: int = 8        # lane segments per path, a bound on the search
    max_follow_offset_m: float = 1.5  # training label: the true future stays this close to the path

    def __post_init__(self):
        if self.max_candidates < 1 or self.max_offset_m <= 0:
            raise ValueError("lanes: max_candidates >= 1 and max_offset_m > 0 are required")


@dataclass
class Candidate:
    """One lane path the actor may follow: ``lanes`` (segment ids in order), ``path`` (K, 2)
    world-frame polyline (the lanes' centerline points) starting at the actor's projection on the
    first lane, ``probability``."""

    lanes: tuple[int, ...]
    path: np.ndarray
    score: float
    probability: float = 0.0


def _nearest_on_segments(points: np.ndarray, a: np.ndarray, b: np.ndarray):
    """(P, 2) points and (S, 2) segment ends -> (P, S) distances and (P, S, 2) nearest points."""
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    u = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / L2, 0.0, 1.0)
    nearest = a[None] + u[..., None] * ab[None]
    return np.linalg.norm(nearest - points[:, None], axis=-1), nearest


class LaneGraph:
    """A map's lane centerlines as one array of segments, built once per scene, so associating an
    actor is one vectorised projection instead of a loop over the lanes."""

    def __init__(self, lanes_map: VectorMap):
        self.map = lanes_map
        lines = [(lid, lane.centerline) for lid, lane in lanes_map.lanes.items() if len(lane.centerline) >= 2]
        self.seg_a = np.concatenate([c[:-1] for _, c in lines]) if lines else np.zeros((0, 2))
        self.seg_b = np.concatenate([c[1:] for _, c in lines]) if lines else np.zeros((0, 2))
        self.seg_lane = np.concatenate([np.full(len(c) - 1, lid) for lid, c in lines]) if lines else np.zeros(0, int)
        self.seg_index = np.concatenate([np.arange(len(c) - 1) for _, c in lines]) if lines else np.zeros(0, int)
        d = self.seg_b - self.seg_a
        self.seg_heading = np.arctan2(d[:, 1], d[:, 0])
        self.connected = any(lane.successors for lane in lanes_map.lanes.values())


def _graph(lanes) -> LaneGraph:
    return lanes if isinstance(lanes, LaneGraph) else LaneGraph(lanes)


def associate(lanes: LaneGraph | VectorMap, position, heading: float, cfg: LaneConfig = LaneConfig()) -> list[tuple]:
    """[(lane id, score, segment index, start point)] of the lanes the actor may be on, best first:
    per lane its nearest centerline point, kept within ``max_offset_m`` and ``max_angle_deg``."""
    g = _graph(lanes)
    if not len(g.seg_a):
        return []
    dist, nearest = _nearest_on_segments(np.asarray(position, float)[None], g.seg_a, g.seg_b)
    dist, nearest = dist[0], nearest[0]
    order = np.lexsort((dist, g.seg_lane))                       # by lane, nearest segment first
    first = order[np.r_[True, g.seg_lane[order][1:] != g.seg_lane[order][:-1]]]
    angle = np.abs(wrap_angle(g.seg_heading[first] - heading))
    ok = (dist[first] <= cfg.max_offset_m) & (angle <= math.radians(cfg.max_angle_deg))
    first, angle = first[ok], angle[ok]
    score = np.exp(-0.5 * (dist[first] / cfg.offset_scale_m) ** 2) * \
        np.exp(-0.5 * (angle / math.radians(cfg.angle_scale_deg)) ** 2)
    out = [(int(g.seg_lane[i]), float(sc), int(g.seg_index[i]), nearest[i]) for i, sc in zip(first, score)]
    return sorted(out, key=lambda x: -x[1])


def _expand(lanes_map: VectorMap, start: tuple, need_m: float, cfg: LaneConfig) -> list[tuple[tuple, np.ndarray]]:
    """Every forward path from ``start`` = (lane id, segment index, start point) that covers ``need_m``."""
    lid, i, point = start
    first = np.vstack([point, lanes_map.lanes[lid].centerline[i + 1:]])
    paths, stack = [], [((lid,), first)]
    while stack:
        ids, line = stack.pop()
        succ = [s for s in lanes_map.lanes[ids[-1]].successors if s in lanes_map.lanes and s not in ids]
        if polyline_length(line) >= need_m or not succ or len(ids) >= cfg.max_depth:
            paths.append((ids, line))
            continue
        for s in succ:
            nxt = lanes_map.lanes[s].centerline
            skip = 1 if np.linalg.norm(nxt[0] - line[-1]) < 1e-6 else 0
            stack.append((ids + (s,), np.vstack([line, nxt[skip:]])))
    return paths


def candidate_paths(lanes: LaneGraph | VectorMap, position, heading: float, speed: float,
                    cfg: LaneConfig = LaneConfig()) -> list[Candidate]:
    """The scored candidate lane paths of one actor (empty when it is on no lane). Pass a
    :class:`LaneGraph` when asking for many actors of one scene."""
    g = _graph(lanes)
    if len(g.seg_a) and not g.connected:
        raise ValueError("lane following needs lane successors, and this map has none (no lane connectivity, as "
                         "in ScenarioNet's nuScenes files): use a source with a lane graph (AV2, WOMD)")
    need = cfg.horizon_s * max(float(speed), cfg.min_speed_mps) * cfg.length_factor + cfg.margin_m
    found: dict[tuple, Candidate] = {}
    for lid, score, i, point in associate(g, position, heading, cfg):
        branches = _expand(g.map, (lid, i, point), need, cfg)
        for ids, line in branches:
            if ids not in found:  # two associated lanes can lead onto the same path: keep the first
                found[ids] = Candidate(ids, line, score / len(branches))
    cands = sorted(found.values(), key=lambda c: -c.score)
    if not cands:
        return []
    best = cands[0].score
    cands = [c for c in cands if c.score >= cfg.min_relative_score * best][:cfg.max_candidates]
    total = sum(c.score for c in cands)
    for c in cands:
        c.probability = c.score / total
    return cands


def path_turn(path: np.ndarray, heading: float, length_m: float | None = None) -> float:
    """Wrapped heading change (rad) from ``heading`` to the path's direction at its end (or at
    ``length_m`` along it)."""
    if length_m is not None:
        seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        k = int(np.clip(np.searchsorted(s, length_m), 2, len(path) - 1))
        path = path[:k + 1]
    d = path[-1] - path[-2]
    return float(wrap_angle(math.atan2(d[1], d[0]) - heading))


def follow_costs(cands: list[Candidate], future_world: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(K,) mean distance (m) from the actor's valid ground-truth future points (world frame) to
    each candidate path; empty without candidates or without a valid future point."""
    pts = future_world if valid is None else future_world[np.asarray(valid, bool)]
    if not cands or len(pts) == 0:
        return np.zeros(0)
    return np.array([_nearest_on_segments(pts, c.path[:-1], c.path[1:])[0].min(axis=1).mean() for c in cands])


def followed_candidate(cands: list[Candidate], future_world: np.ndarray, valid: np.ndarray | None = None) -> int:
    """Index of the candidate the actor actually followed (the smallest :func:`follow_costs`); -1
    without candidates or without a valid future point."""
    costs = follow_costs(cands, future_world, valid)
    return int(np.argmin(costs)) if len(costs) else -1
