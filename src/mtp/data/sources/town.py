"""Procedural town for the built-in synthetic world: a jittered street grid whose nodes
are 4-way intersections, T-junctions (grid edges and dropped streets) and bends.

Right-hand traffic, one lane per direction. Every road lane ends at a stop line
``stop_line_m`` before the node centre; connector lanes (``is_intersection``) join each
incoming lane to every outgoing lane except its own reverse (no U-turns) and are
labelled left / straight / right by their heading change.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from mtp.data.scene import LEFT, RIGHT, STRAIGHT, LaneSegment, VectorMap
from mtp.geometry import resample_polyline, wrap_angle


@dataclass
class LaneGeom:
    """Lane geometry as the traffic simulation needs it (world frame, metres)."""

    id: int
    points: np.ndarray           # (P, 2)
    s: np.ndarray                # (P,) arc length at each point
    heading: np.ndarray          # (P,) tangent heading at each point, unwrapped along the lane
    abs_curvature: np.ndarray    # (P,) |dheading/ds|
    is_connector: bool
    node: int                    # node at the lane's end (road) or the node it crosses (connector)
    maneuver: int = STRAIGHT     # for connectors
    successors: list[int] = field(default_factory=list)
    source_lane: int = -1        # for connectors: the incoming road lane

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def pose_at(self, s: float) -> tuple[float, float, float]:
        """(x, y, heading) at arc length s (clamped to the lane)."""
        x = np.interp(s, self.s, self.points[:, 0])
        y = np.interp(s, self.s, self.points[:, 1])
        return float(x), float(y), float(wrap_angle(np.interp(s, self.s, self.heading)))


@dataclass
class Town:
    map: VectorMap
    lanes: dict[int, LaneGeom]
    road_lanes: list[int]


def _lane_geom(lane_id, pts, is_connector, node, maneuver=STRAIGHT, source_lane=-1) -> LaneGeom:
    d = np.diff(pts, axis=0)
    seg = np.linalg.norm(d, axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    seg_heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    # Tangent at a point: mean of the segments on either side (ends: their one segment).
    heading = np.concatenate([seg_heading[:1], 0.5 * (seg_heading[1:] + seg_heading[:-1]), seg_heading[-1:]])
    curv = np.abs(np.diff(heading)) / np.maximum(seg, 1e-6)
    curv = np.concatenate([curv, curv[-1:]])
    # Smooth over neighbours so a polyline kink does not read as a sharp bend.
    curv = np.convolve(curv, np.ones(3) / 3.0, mode="same")
    return LaneGeom(lane_id, pts, s, heading, curv, is_connector, node, maneuver, source_lane=source_lane)


def _bezier(p0, d0, p1, d1, n=16):
    k = 0.45 * np.linalg.norm(p1 - p0)
    c0, c1 = p0 + d0 * k, p1 - d1 * k
    t = np.linspace(0.0, 1.0, n)[:, None]
    return ((1 - t) ** 3) * p0 + 3 * ((1 - t) ** 2) * t * c0 + 3 * (1 - t) * t ** 2 * c1 + t ** 3 * p1


def _rect(center, u, half_len, half_width):
    n = np.array([-u[1], u[0]])
    return np.array([center + u * half_len + n * half_width, center - u * half_len + n * half_width,
                     center - u * half_len - n * half_width, center + u * half_len - n * half_width])


def _connected(num_nodes, edges) -> bool:
    adj = {i: set() for i in range(num_nodes)}
    for a, b in edges:
        adj[a].add(b)
        adj[b].add(a)
    seen, todo = {0}, [0]
    while todo:
        for j in adj[todo.pop()] - seen:
            seen.add(j)
            todo.append(j)
    return len(seen) == num_nodes


def build_town(rng: np.random.Generator, grid=(4, 4), block_m=(70.0, 110.0), lane_width_m=3.5,
               stop_line_m=9.0, crosswalk_prob=0.7, drop_street_prob=0.15,
               point_spacing_m=2.0) -> Town:
    """A random town; the same generator state gives the same town."""
    nx, ny = grid
    xs = np.concatenate([[0.0], np.cumsum(rng.uniform(*block_m, size=nx - 1))])
    ys = np.concatenate([[0.0], np.cumsum(rng.uniform(*block_m, size=ny - 1))])
    nodes = np.array([(x, y) for y in ys for x in xs])
    idx = lambda i, j: j * nx + i  # noqa: E731
    edges = [(idx(i, j), idx(i + 1, j)) for j in range(ny) for i in range(nx - 1)]
    edges += [(idx(i, j), idx(i, j + 1)) for j in range(ny - 1) for i in range(nx)]

    # Drop some streets between 4-way nodes: they become T-junctions; the grid stays connected.
    degree = np.zeros(len(nodes), int)
    for a, b in edges:
        degree[a] += 1
        degree[b] += 1
    for e in [edges[k] for k in rng.permutation(len(edges))]:
        a, b = e
        if degree[a] == 4 and degree[b] == 4 and rng.random() < drop_street_prob:
            rest = [f for f in edges if f != e]
            if _connected(len(nodes), rest):
                edges, degree[a], degree[b] = rest, degree[a] - 1, degree[b] - 1

    # Rotate the whole town so that world headings are not axis-aligned.
    rot = rng.uniform(-np.pi, np.pi)
    R = np.array([[np.cos(rot), -np.sin(rot)], [np.sin(rot), np.cos(rot)]])
    offset = rng.uniform(-500.0, 500.0, size=2)
    nodes = nodes @ R.T + offset

    half_w = lane_width_m / 2
    lanes: dict[int, LaneGeom] = {}
    incoming: dict[int, list[int]] = {i: [] for i in range(len(nodes))}
    outgoing: dict[int, list[int]] = {i: [] for i in range(len(nodes))}
    reverse: dict[int, int] = {}
    drivable, crosswalks = [], []
    next_id = 1
    for a, b in edges:
        pa, pb = nodes[a], nodes[b]
        length = np.linalg.norm(pb - pa)
        u = (pb - pa) / length
        drivable.append(_rect((pa + pb) / 2, u, length / 2, lane_width_m + 0.5))
        pair = []
        for src, dst, direction in ((a, b, u), (b, a, -u)):
            right = np.array([direction[1], -direction[0]])
            p0 = nodes[src] + direction * stop_line_m + right * half_w
            p1 = nodes[dst] - direction * stop_line_m + right * half_w
            pts = resample_polyline(np.stack([p0, p1]), point_spacing_m)
            lanes[next_id] = _lane_geom(next_id, pts, False, dst)
            incoming[dst].append(next_id)
            outgoing[src].append(next_id)
            pair.append(next_id)
            next_id += 1
        reverse[pair[0]], reverse[pair[1]] = pair[1], pair[0]

    road_lanes = sorted(lanes)
    for node, centre in enumerate(nodes):
        arms = [lanes[lid] for lid in outgoing[node]]
        box = stop_line_m - 3.0
        for arm in arms:
            if rng.random() < crosswalk_prob:
                u = np.array([np.cos(arm.heading[0]), np.sin(arm.heading[0])])
                crosswalks.append(_rect(centre + u * (box + 1.5), u, 1.5, lane_width_m))
        for lin in incoming[node]:
            gin = lanes[lin]
            for lout in outgoing[node]:
                if lout == reverse[lin]:
                    continue
                gout = lanes[lout]
                h0, h1 = gin.heading[-1], gout.heading[0]
                turn = wrap_angle(h1 - h0)
                maneuver = LEFT if turn > np.pi / 4 else RIGHT if turn < -np.pi / 4 else STRAIGHT
                pts = _bezier(gin.points[-1], np.array([np.cos(h0), np.sin(h0)]),
                              gout.points[0], np.array([np.cos(h1), np.sin(h1)]))
                lanes[next_id] = _lane_geom(next_id, pts, True, node, maneuver, source_lane=lin)
                lanes[next_id].successors = [lout]
                gin.successors.append(next_id)
                next_id += 1

    # Intersection areas: hull of the connectors' lane boundaries, so every turn is drivable.
    for node in range(len(nodes)):
        pts = [lanes[c].points[:, None] + np.stack([-np.sin(lanes[c].heading), np.cos(lanes[c].heading)], 1)[:, None]
               * np.array([[-half_w], [half_w]]) for lin in incoming[node] for c in lanes[lin].successors]
        if pts:
            hull = cv2.convexHull(np.concatenate(pts).reshape(-1, 2).astype(np.float32))[:, 0]
            drivable.append(hull.astype(np.float64))

    predecessors: dict[int, list[int]] = {lid: [] for lid in lanes}
    for lid, g in lanes.items():
        for succ in g.successors:
            predecessors[succ].append(lid)
    segments = {}
    for lid, g in lanes.items():
        normal = np.stack([-np.sin(g.heading), np.cos(g.heading)], axis=1)
        segments[lid] = LaneSegment(
            id=lid, centerline=g.points, left_boundary=g.points + normal * half_w,
            right_boundary=g.points - normal * half_w, successors=tuple(g.successors),
            predecessors=tuple(predecessors[lid]), is_intersection=g.is_connector)
    return Town(VectorMap(segments, drivable, crosswalks), lanes, road_lanes)
