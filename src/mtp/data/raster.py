"""Actor-centric BEV rasters (the paper's input: 300x300 RGB, 0.2 m/px, heading up).

:class:`RenderContext` owns the raster geometry. Pixel coordinates are ``(u, v)`` =
(column, row), rows growing downward, pixel ``(r, c)`` centred on ``(u, v) = (c, r)``.
The actor sits at ``(u0, v0) = actor_position * size`` with its heading pointing up
(-v) and its left pointing left (-u)::

    u = u0 - y_actor / resolution,   v = v0 - x_actor / resolution

Layers draw in a fixed order onto an RGB uint8 image: drivable area, crosswalks, lane
centerlines coloured by their direction relative to the actor, for lane-following rasters the
lane path to follow (``followed_lane``: light pink over the RGB layers, or its own 4th channel),
other actors' boxes with their history fading out, and the target actor (with its history) in
its own colour. With ``traffic_lights`` (off by default; the paper has no such layer) the lanes a
signal controls are drawn over the lane layer in the signal's colour at t (sources with signal
states: WOMD). ``drop_layers`` leaves any of :data:`LAYERS` out, for test-time ablations (``eval.py
ablate=[…]``); none is left out by default.
Drawing uses OpenCV with ``SHIFT`` fractional bits, i.e. sub-pixel vertex positions.
"""
from __future__ import annotations

import colorsys
from dataclasses import dataclass

import cv2
import numpy as np

from mtp.data.scene import LIGHT_CAUTION, LIGHT_GO, LIGHT_STOP, Scene
from mtp.geometry import actor_from_world, box_corners, wrap_angle

SHIFT = 4  # fractional bits of OpenCV vertex coordinates: 1/16 px
DRIVABLE_RGB = (70, 70, 70)
CROSSWALK_RGB = (130, 130, 130)
ACTOR_RGB = (255, 190, 0)
TARGET_RGB = (255, 255, 255)
FOLLOWED_LANE_RGB = (255, 182, 193)  # light pink, as in the paper's lane-following figure
FOLLOWED_LANE_MODES = ("none", "overlay", "channel")
# Layers a raster can be drawn without (``raster.drop_layers``; none dropped is the paper's raster): test-time
# ablations of what a model leans on. ``lane_direction`` draws every lane in the colour of a lane along the
# actor's heading (the lanes stay, their direction goes); ``history`` draws every actor at t only (no fading past).
LAYERS = ("drivable", "crosswalks", "lanes", "lane_direction", "lights", "actors", "history", "target")
LIGHT_RGB = {LIGHT_STOP: (255, 0, 0), LIGHT_CAUTION: (255, 215, 0), LIGHT_GO: (0, 230, 0)}
LANE_HUE_BINS = 36  # relative lane direction quantised to 10 degrees
LANE_CELL_M = 8.0   # grid cell (m) of the per-cell lane and area candidate lists


def lane_palette(bins: int = LANE_HUE_BINS) -> np.ndarray:
    """(bins, 3) RGB: bin b holds relative direction ``-pi + (b + 0.5) * 2pi / bins``.

    Hue goes round the colour wheel with the relative direction, so lanes along the actor's
    heading and lanes against it get opposite colours. Saturation < 1 keeps every lane
    colour distinct from the white target actor.
    """
    hues = (np.arange(bins) + 0.5) / bins
    return np.array([[round(255 * c) for c in colorsys.hsv_to_rgb(h, 0.85, 0.85)] for h in hues], np.uint8)


def _simplify(line: np.ndarray, tol_m: float) -> np.ndarray:
    """Douglas-Peucker simplification of a (P, 2) polyline, end points kept."""
    if len(line) <= 2:
        return line
    origin = line[0]
    out = cv2.approxPolyDP((line - origin).astype(np.float32).reshape(-1, 1, 2), tol_m, False)
    return out.reshape(-1, 2).astype(np.float64) + origin


def _union(polys: list[np.ndarray], cell_m: float, max_cells: int = 8192) -> list[np.ndarray]:
    """Disjoint outlines (outer boundaries and holes) of the union of ``polys``.

    Map areas overlap (road rectangles and intersections, adjacent AV2 areas); drawn in
    one even-odd fill their overlaps would cancel. The union is traced once per scene on a
    grid of ``cell_m`` (half a raster pixel) and simplified to the same tolerance.
    """
    polys = [p for p in polys if len(p) >= 3]
    if len(polys) <= 1:
        return polys
    lo = np.min([p.min(0) for p in polys], axis=0) - 2 * cell_m
    hi = np.max([p.max(0) for p in polys], axis=0) + 2 * cell_m
    cell = max(cell_m, float(np.max(hi - lo)) / max_cells)
    shape = np.ceil((hi - lo) / cell).astype(int) + 1
    mask = np.zeros((shape[1], shape[0]), np.uint8)
    for p in polys:
        cv2.fillPoly(mask, [np.round((p - lo) / cell * (1 << SHIFT)).astype(np.int32)], 255, cv2.LINE_8, SHIFT)
    contours, _ = cv2.findContours(mask, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    out = []
    for c in contours:
        c = cv2.approxPolyDP(c, 1.0, True).reshape(-1, 2)
        if len(c) >= 3:
            out.append(c.astype(np.float64) * cell + lo)
    return out


class RenderContext:
    """Raster geometry: size S (px), resolution (m/px) and where the actor sits."""

    def __init__(self, size: int = 300, resolution: float = 0.2, actor_position=(0.5, 0.75)):
        if size < 8:
            raise ValueError(f"raster.size must be >= 8 px, got {size}")
        if resolution <= 0:
            raise ValueError(f"raster.resolution must be > 0 m/px, got {resolution}")
        if len(actor_position) != 2 or not all(0.0 <= float(a) <= 1.0 for a in actor_position):
            raise ValueError(f"raster.actor_position must be two fractions of the raster size in [0, 1] "
                             f"(column, row), got {list(actor_position)}")
        self.size, self.resolution = int(size), float(resolution)
        self.u0, self.v0 = actor_position[0] * self.size, actor_position[1] * self.size
        r = 1.0 / self.resolution
        self.raster_from_actor = np.array([[0.0, -r, self.u0], [-r, 0.0, self.v0], [0.0, 0.0, 1.0]])
        # Radius (m) around the actor that covers the whole image: culling bound.
        corners = np.array([[0, 0], [self.size, 0], [0, self.size], [self.size, self.size]], float)
        self.view_radius_m = float(np.max(np.linalg.norm(corners - [self.u0, self.v0], axis=1))) * self.resolution

    def raster_from_world(self, position, heading: float) -> np.ndarray:
        """3x3 transform from world coordinates to pixel (u, v) for an actor pose."""
        return self.raster_from_actor @ actor_from_world(np.asarray(position, float), heading)

    @property
    def field_of_view_m(self) -> float:
        return self.size * self.resolution


@dataclass(frozen=True)
class RasterConfig:
    size: int = 300
    resolution: float = 0.2
    actor_position: tuple = (0.5, 0.75)
    history_frames: int = 10      # boxes drawn per actor: now and the 9 steps before
    history_stride: int = 1       # steps between drawn history frames
    lane_thickness: int = 1
    antialias: bool = False
    channels: int = 3
    followed_lane: str = "none"       # none | overlay | channel (lane-following rasters)
    followed_lane_width_m: float = 2.0
    traffic_lights: bool = False      # draw each controlled lane in its signal's colour at t (not in the paper)
    drop_layers: tuple = ()           # layers left out (LAYERS), for test-time ablations; () = every layer

    def __post_init__(self):
        unknown = [name for name in self.drop_layers if name not in LAYERS]
        if unknown:
            raise ValueError(f"raster.drop_layers: unknown layer(s) {', '.join(map(str, unknown))}; "
                             f"expected any of {', '.join(LAYERS)}")
        if self.followed_lane not in FOLLOWED_LANE_MODES:
            raise ValueError(f"raster.followed_lane must be one of {'|'.join(FOLLOWED_LANE_MODES)}, "
                             f"got '{self.followed_lane}'")
        self.context()   # size, resolution and actor_position checked when the config is built
        want = 4 if self.followed_lane == "channel" else 3
        if self.channels != want:
            raise ValueError(f"raster.channels must be {want} with raster.followed_lane={self.followed_lane} "
                             f"(RGB{' + the followed lane' if want == 4 else ''}), got {self.channels}")

    def context(self) -> RenderContext:
        return RenderContext(self.size, self.resolution, tuple(self.actor_position))


class SceneRasterizer:
    """Renders any ``(track, t)`` of one scene; map geometry is prepared once per scene."""

    def __init__(self, scene: Scene, cfg: RasterConfig):
        self.cfg, self.ctx, self.scene = cfg, cfg.context(), scene
        self.line = cv2.LINE_AA if cfg.antialias else cv2.LINE_8
        self.palette = [tuple(int(c) for c in rgb) for rgb in lane_palette()]
        m = scene.map
        # Lane centerlines as independent segments (Ns, 2, 2) sorted by world heading,
        # simplified to a quarter pixel: collinear points cost draw calls, not pixels.
        tol = 0.25 * cfg.resolution
        segs = [np.stack([c[:-1], c[1:]], axis=1) for c in (_simplify(ln.centerline, tol) for ln in m.lanes.values())
                if len(c) >= 2]
        segments = np.concatenate(segs) if segs else np.zeros((0, 2, 2))
        d = segments[:, 1] - segments[:, 0]
        heading = np.arctan2(d[:, 1], d[:, 0])
        order = np.argsort(heading, kind="stable")
        self.segments, self.seg_heading = np.ascontiguousarray(segments[order]), heading[order]
        self.seg_mid = self.segments.mean(axis=1)
        self.seg_half = 0.5 * np.linalg.norm(d[order], axis=1)
        self._lane_cells: dict = {}
        # Traffic-light layer: the controlled lanes' simplified centre lines, in TrafficLights column order.
        lights = scene.traffic_lights if cfg.traffic_lights else None
        self.light_state = None if lights is None else lights.state
        self.light_lanes = [] if lights is None else [
            _simplify(m.lanes[int(lid)].centerline, tol) if int(lid) in m.lanes else None for lid in lights.lane_ids]
        self.drivable = self._polygons(_union(m.drivable_areas, 0.5 * cfg.resolution))
        self.crosswalks = self._polygons(_union(m.crosswalks, 0.5 * cfg.resolution))
        tr = scene.tracks
        # Time-major copies, so that one step's (or one history window's) actors are one slice:
        # positions (T, N, 2) with invalid steps far away so they never pass the distance cull,
        # validity (T, N), and every box of every track at every step (T, N, 4, 2), world frame.
        self.nearby_pos = np.ascontiguousarray(np.where(tr.valid[..., None], tr.position, 1e9).transpose(1, 0, 2))
        self.valid_tn = np.ascontiguousarray(tr.valid.T)
        # Largest distance a box edge can lie from its centre at t within the drawn history.
        step = np.linalg.norm(np.diff(tr.position, axis=1), axis=-1)
        step = step[tr.valid[:, 1:] & tr.valid[:, :-1]]           # between valid steps only
        fastest = float(np.nanmax(step, initial=0.0)) if step.size else 0.0
        reach_m = fastest * cfg.history_stride * (cfg.history_frames - 1) + 0.5 * float(
            np.linalg.norm(tr.size, axis=1).max(initial=0.0))
        self.margin_px = reach_m / cfg.resolution + 2.0
        fades = (np.arange(cfg.history_frames) + 1) / cfg.history_frames  # oldest dimmest
        self.actor_colors = [tuple(int(round(c * f)) for c in ACTOR_RGB) for f in fades]
        self.target_colors = [tuple(int(round(c * f)) for c in TARGET_RGB) for f in fades]
        self.corners = np.ascontiguousarray(box_corners(np.nan_to_num(tr.position), np.nan_to_num(tr.heading),
                                                        tr.size[:, None, 0], tr.size[:, None, 1]).transpose(1, 0, 2, 3))

    @staticmethod
    def _polygons(polys):
        """Outlines as one (P, 2) point array plus each outline's [start, end) in it, with a culling
        circle each, and a cache of per-cell candidate lists (see :meth:`_cell_polygons`)."""
        polys = [p for p in polys if len(p) >= 3]
        points = np.concatenate(polys) if polys else np.zeros((0, 2))
        ends = np.cumsum([len(p) for p in polys]).astype(np.int64)
        bounds = np.stack([ends - np.array([len(p) for p in polys], np.int64), ends], axis=1) if polys else \
            np.zeros((0, 2), np.int64)
        centre = np.array([p.mean(0) for p in polys]).reshape(-1, 2)
        radius = np.array([np.linalg.norm(p - c, axis=1).max() for p, c in zip(polys, centre)])
        return points, bounds, centre, radius, {}

    @staticmethod
    def _cell(centre) -> tuple[int, int]:
        return int(np.floor(centre[0] / LANE_CELL_M)), int(np.floor(centre[1] / LANE_CELL_M))

    def _cell_polygons(self, polygons, centre):
        """The outlines that may reach the view of an actor anywhere in ``centre``'s grid cell:
        their points as one contiguous array and the cut indices between outlines."""
        points, bounds, pc, pr, cells = polygons
        key = self._cell(centre)
        hit = cells.get(key)
        if hit is None:
            cc = (np.array(key, float) + 0.5) * LANE_CELL_M
            reach = self.ctx.view_radius_m + pr + LANE_CELL_M / np.sqrt(2.0) + 1e-6
            near = bounds[np.linalg.norm(pc - cc, axis=1) < reach]
            pts = np.concatenate([points[a:b] for a, b in near]) if len(near) else np.zeros((0, 2))
            hit = cells[key] = (pts, np.cumsum(near[:, 1] - near[:, 0])[:-1])
        return hit

    def _fill(self, img, polys_px, color):
        # One call fills several polygons with the even-odd rule: right for boxes, which do
        # not overlap within one frame, and for the map areas once _union made them disjoint.
        if len(polys_px):
            cv2.fillPoly(img, polys_px, color, self.line, SHIFT)

    @staticmethod
    def _to_px(M, pts):
        """(..., 2) world points -> (..., 2) int32 pixel coordinates with SHIFT fractional bits.

        ``cv2.transform`` with the scale folded into M (exact: a power of two) gives the same
        numbers as ``pts @ M[:2, :2].T + M[:2, 2]`` then scaling, at a third of the cost."""
        pts = np.ascontiguousarray(pts, np.float64)
        out = cv2.transform(pts.reshape(-1, 1, 2), M[:2] * (1 << SHIFT)) if pts.size else pts
        return np.rint(out).astype(np.int32).reshape(pts.shape)

    def _lane_candidates(self, centre):
        """Segments that may reach the view of an actor anywhere in ``centre``'s grid cell.

        Cells are LANE_CELL_M wide; a cell keeps (heading-sorted) every segment whose midpoint
        lies within view radius + half its length + half the cell diagonal of the cell centre,
        a superset of what any actor in the cell can see. Built on first use, so memory grows
        with the cells the scene's actors visit, not with the map."""
        key = self._cell(centre)
        hit = self._lane_cells.get(key)
        if hit is None:
            cc = (np.array(key, float) + 0.5) * LANE_CELL_M
            reach = self.ctx.view_radius_m + self.seg_half + LANE_CELL_M / np.sqrt(2.0) + 1e-6
            keep = np.flatnonzero(np.linalg.norm(self.seg_mid - cc, axis=1) < reach)
            hit = self._lane_cells[key] = (np.ascontiguousarray(self.segments[keep]), self.seg_heading[keep])
        return hit

    def _area_layer(self, img, M, centre, polygons, color):
        points, cuts = self._cell_polygons(polygons, centre)
        if len(points):
            self._fill(img, np.split(self._to_px(M, points), cuts), color)

    def _lane_layer(self, img, M, centre, heading):
        segments, seg_heading = self._lane_candidates(centre)
        if not len(segments):
            return
        px = self._to_px(M, segments)                        # (K, 2, 2)
        # Only segments whose pixel bounding box meets the image (with the line width as margin).
        margin = (self.cfg.lane_thickness + 2) << SHIFT
        lo, hi = np.minimum(px[:, 0], px[:, 1]), np.maximum(px[:, 0], px[:, 1])
        keep = ((hi > -margin) & (lo < (self.ctx.size << SHIFT) + margin)).all(axis=1)
        px, seg_heading = px[keep], seg_heading[keep]
        if not len(px):
            return
        if "lane_direction" in self.cfg.drop_layers:         # every lane in the colour of one along the heading
            cv2.polylines(img, px, False, self.palette[LANE_HUE_BINS // 2], self.cfg.lane_thickness, self.line, SHIFT)
            return
        rel = wrap_angle(seg_heading - heading)
        # Segments are sorted by world heading, so the relative heading rises from one index w
        # round to w - 1: rotating by w sorts by colour bin without a sort.
        w = int(np.argmin(rel))
        if w:
            px, rel = np.concatenate((px[w:], px[:w])), np.concatenate((rel[w:], rel[:w]))
        bins = ((rel + np.pi) * (LANE_HUE_BINS / (2 * np.pi))).astype(int) % LANE_HUE_BINS
        steps = np.diff(bins)
        if (steps < 0).any():                                # a bin rounded over the wrap: sort
            order = np.argsort(bins, kind="stable")
            bins, px = bins[order], px[order]
            steps = np.diff(bins)
        starts = np.flatnonzero(steps) + 1
        colours = [int(bins[0])] + bins[starts].tolist()
        edges = [0] + starts.tolist() + [len(bins)]
        for b, lo, hi in zip(colours, edges[:-1], edges[1:]):  # one call per colour, in ascending bin order
            cv2.polylines(img, px[lo:hi], False, self.palette[b], self.cfg.lane_thickness, self.line, SHIFT)

    def _actor_layers(self, img, M, track: int, t: int):
        F, stride = self.cfg.history_frames, self.cfg.history_stride
        first = max(F - 1 - t // stride, 0)          # history frames before the scene starts are skipped
        if "history" in self.cfg.drop_layers:        # the boxes at t only, at full brightness
            first = F - 1
        window = slice(t - stride * (F - 1 - first), t + 1, stride)    # the drawn steps, oldest first
        # Cull by the position at t, in pixels, with a margin no history box can exceed.
        uv = cv2.transform(self.nearby_pos[t].reshape(-1, 1, 2), M[:2]).reshape(-1, 2)
        S, m = self.ctx.size, self.margin_px
        inside = ((uv > -m) & (uv < S + m)).all(axis=1)
        inside[track] = False
        others = np.flatnonzero(inside)
        if len(others) and "actors" not in self.cfg.drop_layers:
            px = self._to_px(M, self.corners[window, others])    # (F', n, 4, 2)
            valid = self.valid_tn[window, others]                # (F', n)
            every, some = valid.all(axis=1), valid.any(axis=1)
            for k in range(len(px)):  # oldest first: newer boxes paint over older ones
                if every[k]:
                    self._fill(img, px[k], self.actor_colors[first + k])
                elif some[k]:
                    self._fill(img, px[k][valid[k]], self.actor_colors[first + k])
        if "target" in self.cfg.drop_layers:
            return
        px = self._to_px(M, self.corners[window, track])         # (F', 4, 2)
        for k in np.flatnonzero(self.valid_tn[window, track]):
            self._fill(img, px[k:k + 1], self.target_colors[first + k])

    def _light_layer(self, img, M, t: int) -> None:
        """Each lane a traffic light controls, in red / yellow / green by its state at t, one px wider
        than the lane layer (unknown states are not drawn)."""
        if self.light_state is None or t >= len(self.light_state):
            return
        for code, rgb in LIGHT_RGB.items():
            lanes = [self._to_px(M, self.light_lanes[k]) for k in np.flatnonzero(self.light_state[t] == code)
                     if self.light_lanes[k] is not None]
            if lanes:
                cv2.polylines(img, lanes, False, rgb, self.cfg.lane_thickness + 1, self.line, SHIFT)

    def _followed_lane_layer(self, img, M, path_world: np.ndarray, color) -> None:
        width = max(int(round(self.cfg.followed_lane_width_m / self.cfg.resolution)), 1)
        cv2.polylines(img, [self._to_px(M, path_world)], False, color, width, self.line, SHIFT)

    def render(self, track: int, t: int, out: np.ndarray | None = None,
               lane_path: np.ndarray | None = None) -> np.ndarray:
        """(S, S, C) uint8 raster of ``track`` at step ``t``: RGB, and for lane-following rasters
        (``raster.followed_lane``) the (K, 2) world-frame ``lane_path`` to follow drawn over it
        (``overlay``) or as a 4th channel (``channel``)."""
        mode = self.cfg.followed_lane
        if mode != "none" and lane_path is None:
            raise ValueError(f"raster.followed_lane={mode}: render() needs the lane path to follow")
        tr = self.scene.tracks
        if not tr.valid[track, t]:
            raise ValueError(f"scene {self.scene.id}: track {tr.ids[track]} is not valid at step {t}")
        centre, heading = tr.position[track, t], float(tr.heading[track, t])
        M = self.ctx.raster_from_world(centre, heading)
        S = self.ctx.size
        full = np.zeros((S, S, self.cfg.channels), np.uint8) if out is None else out
        # OpenCV draws on contiguous images only: RGB goes to its own buffer when there is a 4th channel.
        img = np.zeros((S, S, 3), np.uint8) if self.cfg.channels > 3 else full
        img[...] = 0
        drop = self.cfg.drop_layers
        if "drivable" not in drop:
            self._area_layer(img, M, centre, self.drivable, DRIVABLE_RGB)
        if "crosswalks" not in drop:
            self._area_layer(img, M, centre, self.crosswalks, CROSSWALK_RGB)
        if "lanes" not in drop:
            self._lane_layer(img, M, centre, heading)
        if "lights" not in drop:
            self._light_layer(img, M, t)
        if mode == "overlay":
            self._followed_lane_layer(img, M, lane_path, FOLLOWED_LANE_RGB)
        self._actor_layers(img, M, track, t)
        if mode == "channel":
            lane = np.zeros((S, S), np.uint8)
            self._followed_lane_layer(lane, M, lane_path, 255)
            full[..., :3], full[..., 3] = img, lane
        return full
