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
from dataclasses import dataclass, field

import numpy as np

from mtp.geometry import polyline_length, resample_polyline, wrap_angle
from mtp.scene import VectorMap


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
    spacing_m: float = 0.5
    max_depth: int = 8        # lane segments per path, a bound on the search
    max_follow_offset_m: float = 1.5  # training label: the true future stays this close to the path

    def __post_init__(self):
        if self.max_candidates < 1 or self.max_offset_m <= 0 or self.spacing_m <= 0:
            raise ValueError("lanes: max_candidates >= 1, max_offset_m > 0 and spacing_m > 0 are required")


@dataclass
class Candidate:
    """One lane path the actor may follow: ``lanes`` (segment ids in order), ``path`` (K, 2)
    world-frame polyline starting at the actor's projection on the first lane, ``probability``."""

    lanes: tuple[int, ...]
    path: np.ndarray
    score: float
    probability: float = 0.0
    meta: dict = field(default_factory=dict)


def _project(line: np.ndarray, point: np.ndarray):
    """Nearest point of a polyline: (distance, segment index, fraction along it, direction)."""
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    u = np.clip(((point - a) * ab).sum(1) / L2, 0.0, 1.0)
    nearest = a + u[:, None] * ab
    d = np.linalg.norm(nearest - point, axis=1)
    i = int(np.argmin(d))
    return float(d[i]), i, float(u[i]), math.atan2(ab[i, 1], ab[i, 0]), nearest[i]


def associate(lanes_map: VectorMap, position, heading: float, cfg: LaneConfig = LaneConfig()) -> list[tuple]:
    """[(lane id, score, segment index, start point)] of the lanes the actor may be on, best first."""
    position = np.asarray(position, float)
    out = []
    for lid, lane in lanes_map.lanes.items():
        line = lane.centerline
        if len(line) < 2 or np.min(np.abs(line - position).max(1)) > cfg.max_offset_m + 50.0:
            continue  # cheap reject before projecting
        dist, i, _, direction, nearest = _project(line, position)
        angle = abs(wrap_angle(direction - heading))
        if dist <= cfg.max_offset_m and angle <= math.radians(cfg.max_angle_deg):
            score = math.exp(-0.5 * (dist / cfg.offset_scale_m) ** 2) * \
                math.exp(-0.5 * (angle / math.radians(cfg.angle_scale_deg)) ** 2)
            out.append((lid, score, i, nearest))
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


def candidate_paths(lanes_map: VectorMap, position, heading: float, speed: float,
                    cfg: LaneConfig = LaneConfig()) -> list[Candidate]:
    """The scored candidate lane paths of one actor (empty when it is on no lane)."""
    need = cfg.horizon_s * max(float(speed), cfg.min_speed_mps) * cfg.length_factor + cfg.margin_m
    found: dict[tuple, Candidate] = {}
    for lid, score, i, point in associate(lanes_map, position, heading, cfg):
        branches = _expand(lanes_map, (lid, i, point), need, cfg)
        for ids, line in branches:
            if ids not in found:  # two associated lanes can lead onto the same path: keep the first
                path = resample_polyline(line, cfg.spacing_m)
                found[ids] = Candidate(ids, path, score / len(branches))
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


def distance_to_path(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """(P,) distance from each of (P, 2) points to the (K, 2) polyline."""
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.maximum((ab * ab).sum(1), 1e-12)
    u = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / L2, 0.0, 1.0)          # (P, K-1)
    nearest = a[None] + u[..., None] * ab[None]
    return np.linalg.norm(nearest - points[:, None], axis=-1).min(axis=1)


def followed_candidate(cands: list[Candidate], future_world: np.ndarray, valid: np.ndarray | None = None) -> int:
    """Index of the candidate the actor actually followed: the smallest mean distance from its
    (valid) ground-truth future points (world frame) to the candidate path; -1 without candidates
    or without a valid future point."""
    pts = future_world if valid is None else future_world[np.asarray(valid, bool)]
    if not cands or len(pts) == 0:
        return -1
    return int(np.argmin([distance_to_path(pts, c.path).mean() for c in cands]))
