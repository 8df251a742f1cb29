"""Pictures of predictions: drawn onto rasters (actor frame, through the render context), as image
grids, and whole scenes in the world frame (map, every actor, every predicted mode coloured by its
probability, the ground truth) as PNG or an animated GIF over the scene's timeline.

Used by ``src/visualize.py`` (:mod:`mtp.run.visualize`), by the validation pictures logged during
training (:class:`mtp.run.callbacks.ValidationPictures`) and by the report figures.
"""
from __future__ import annotations

import io
from pathlib import Path

import cv2
import matplotlib
import numpy as np

from mtp.data.raster import SHIFT, RenderContext
from mtp.data.scene import Scene
from mtp.data.store import atomic_write_bytes
from mtp.geometry import box_corners, transform_points

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.collections import LineCollection, PolyCollection  # noqa: E402

PROB_CMAP = "plasma"      # mode probability 0 (dark) .. 1 (bright)
GT_RGB = (0, 200, 0)


def draw_trajectory(img: np.ndarray, ctx: RenderContext, points_actor: np.ndarray, rgb, thickness: int = 1,
                    radius: int = 0) -> np.ndarray:
    """Draw an (H, 2) actor-frame trajectory onto an (S, S, 3) raster in place."""
    px = np.round(transform_points(ctx.raster_from_actor, points_actor) * (1 << SHIFT)).astype(np.int32)
    cv2.polylines(img, [px], False, tuple(int(c) for c in rgb), thickness, cv2.LINE_AA, SHIFT)
    if radius:
        cv2.circle(img, tuple(int(v) for v in px[-1]), radius << SHIFT, tuple(int(c) for c in rgb), -1,
                   cv2.LINE_AA, SHIFT)
    return img


def grid(images: list[np.ndarray], labels: list[str], cols: int, scale: int = 1, pad: int = 4) -> np.ndarray:
    """Tile equally sized RGB images with a caption strip under each."""
    h, w = images[0].shape[:2]
    h, w = h * scale, w * scale
    cap = 22
    rows = (len(images) + cols - 1) // cols
    out = np.full((rows * (h + cap + pad) + pad, cols * (w + pad) + pad, 3), 255, np.uint8)
    for k, (img, text) in enumerate(zip(images, labels)):
        r, c = divmod(k, cols)
        y, x = pad + r * (h + cap + pad), pad + c * (w + pad)
        out[y:y + h, x:x + w] = cv2.resize(img, (w, h), interpolation=cv2.INTER_NEAREST)
        cv2.putText(out, text, (x + 2, y + h + 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def write_png(path, rgb: np.ndarray) -> None:
    """Atomic PNG write of an RGB image."""
    ok, buf = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise ValueError(f"{path}: PNG encoding failed")
    atomic_write_bytes(Path(path), [buf.tobytes()])


def mode_colors(probs: np.ndarray) -> np.ndarray:
    """(M,) probabilities -> (M, 3) uint8 RGB on the ``PROB_CMAP`` colour scale (0 dark, 1 bright)."""
    rgba = matplotlib.colormaps[PROB_CMAP](np.clip(np.asarray(probs, float), 0.0, 1.0))
    return np.round(rgba[..., :3] * 255).astype(np.uint8).reshape(-1, 3)


def prediction_picture(raster: np.ndarray, ctx: RenderContext, traj: np.ndarray, probs: np.ndarray,
                       future: np.ndarray | None = None, future_valid: np.ndarray | None = None,
                       scale: int = 2) -> np.ndarray:
    """One raster with its predictions: (C, S, S) or (S, S, C) uint8 raster (its RGB channels), (M, H, 2)
    actor-frame modes (m) and (M,) probabilities, optional (H, 2) ground truth with its (H,) mask.
    The ground truth is green, the modes coloured by probability (most likely drawn last, thickest).
    Returns (scale*S, scale*S, 3) RGB."""
    img = np.asarray(raster)
    if img.shape[0] in (3, 4) and img.shape[0] < img.shape[-1]:
        img = img.transpose(1, 2, 0)
    img = np.ascontiguousarray(img[..., :3])
    big = RenderContext(ctx.size * scale, ctx.resolution / scale, (ctx.u0 / ctx.size, ctx.v0 / ctx.size))
    img = cv2.resize(img, (big.size, big.size), interpolation=cv2.INTER_NEAREST)
    if future is not None:
        keep = np.ones(len(future), bool) if future_valid is None else np.asarray(future_valid, bool)
        if keep.any():
            draw_trajectory(img, big, np.asarray(future, float)[keep], GT_RGB, thickness=2, radius=2)
    colors = mode_colors(probs)
    for m in np.argsort(probs):
        draw_trajectory(img, big, np.asarray(traj[m], float), colors[m], thickness=1 + int(round(2 * probs[m])),
                        radius=2)
    return img


def prediction_grid(rasters, ctx: RenderContext, traj, probs, future=None, future_valid=None, cols: int = 4,
                    scale: int = 2) -> np.ndarray:
    """A grid of :func:`prediction_picture` over a batch: (B, C, S, S) rasters, (B, M, H, 2) modes,
    (B, M) probabilities, optional (B, H, 2) ground truth and (B, H) mask; each caption lists the
    mode probabilities, most likely first."""
    pics, labels = [], []
    for b in range(len(traj)):
        pics.append(prediction_picture(rasters[b], ctx, traj[b], probs[b],
                                       None if future is None else future[b],
                                       None if future_valid is None else future_valid[b], scale))
        labels.append("p " + " ".join(f"{p:.2f}" for p in sorted(probs[b], reverse=True)[:4]))
    return grid(pics, labels, cols=min(cols, len(pics)))


def scene_extent(scene: Scene, t: int, predictions: list[dict], margin_m: float = 15.0):
    """A square world-frame view (lower, upper corner) around the predicted actors' tracks and modes of
    every dict in ``predictions`` (one per GIF frame, or one), else the actors valid at ``t``."""
    tr = scene.tracks
    pts = [np.asarray(p["traj"]).reshape(-1, 2) for p in predictions if len(p["traj"])]
    rows = sorted({tr.ids.index(str(i)) for p in predictions for i in p["track_id"]})
    pts.append(tr.position[rows][tr.valid[rows]] if rows else tr.position[:, t][tr.valid[:, t]])
    pts = np.concatenate(pts)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        lanes = scene.map.lanes
        pts = np.concatenate([ln.centerline for ln in lanes.values()]) if lanes else np.zeros((1, 2))
    lo, hi = pts.min(axis=0) - margin_m, pts.max(axis=0) + margin_m
    half, mid = 0.5 * float(max(hi - lo)), 0.5 * (lo + hi)
    return mid - half, mid + half


def _draw_scene(ax, scene: Scene, t: int, predictions: dict | None, history_steps: int) -> bool:
    """Draw ``scene`` at step ``t`` into ``ax`` (what :func:`scene_figure` shows); True when a ground truth
    was drawn (the legend's one entry)."""
    tr = scene.tracks
    m = scene.map
    if m.drivable_areas:
        ax.add_collection(PolyCollection([np.asarray(p) for p in m.drivable_areas], facecolors="0.88",
                                         edgecolors="none", zorder=0))
    if m.crosswalks:
        ax.add_collection(PolyCollection([np.asarray(p) for p in m.crosswalks], facecolors="0.75",
                                         edgecolors="none", zorder=1))
    if m.lanes:
        ax.add_collection(LineCollection([ln.centerline for ln in m.lanes.values()], colors="0.55",
                                         linewidths=0.6, zorder=2))
    predicted = set() if predictions is None else {str(i) for i in predictions["track_id"]}
    now = np.flatnonzero(tr.valid[:, t])
    boxes = box_corners(tr.position[now, t], tr.heading[now, t], tr.size[now, 0], tr.size[now, 1])
    is_pred = np.array([tr.ids[i] in predicted for i in now], bool)
    ax.add_collection(PolyCollection(list(boxes[~is_pred]), facecolors="#f0b400", edgecolors="#805f00",
                                     linewidths=0.5, zorder=4))
    ax.add_collection(PolyCollection(list(boxes[is_pred]), facecolors="#1f4e9c", edgecolors="black",
                                     linewidths=0.7, zorder=6))
    lo = max(t - history_steps, 0)
    for i in now:
        h = tr.position[i, lo:t + 1][tr.valid[i, lo:t + 1]]
        if len(h) > 1:
            ax.plot(h[:, 0], h[:, 1], color="#1f4e9c" if tr.ids[i] in predicted else "#b08400", lw=1.0,
                    alpha=0.6, zorder=3)
    cmap = matplotlib.colormaps[PROB_CMAP]
    shown_gt = False
    if predictions is not None:
        for k, tid in enumerate(predictions["track_id"]):
            i = tr.ids.index(str(tid))
            H = predictions["traj"].shape[2]
            fut = tr.position[i, t + 1:t + 1 + H][tr.valid[i, t + 1:t + 1 + H]]
            if len(fut):
                ax.plot(fut[:, 0], fut[:, 1], color="#00b000", lw=2.0, zorder=7,
                        label=None if shown_gt else "ground truth")
                shown_gt = True
            probs = np.asarray(predictions["probs"][k])
            for mode in np.argsort(probs):
                p = float(probs[mode])
                xy = np.asarray(predictions["traj"][k, mode])
                ax.plot(xy[:, 0], xy[:, 1], color=cmap(p), lw=0.8 + 2.5 * p, zorder=8 + p)
                ax.plot(xy[-1, 0], xy[-1, 1], "o", color=cmap(p), ms=3 + 3 * p, zorder=8 + p)
    return shown_gt


def _draw(ax, scene: Scene, t: int, predictions: dict | None, title: str, margin_m: float, history_steps: int,
          extent) -> None:
    """A scene picture's content into ``ax``: the scene (:func:`_draw_scene`), the legend where a ground truth is
    drawn, the view (square, world frame, metres) and the title."""
    if _draw_scene(ax, scene, t, predictions, history_steps):
        ax.legend(loc="upper right", fontsize=8)
    lo_xy, hi_xy = extent if extent is not None else scene_extent(
        scene, t, [] if predictions is None else [predictions], margin_m)
    ax.set_xlim(lo_xy[0], hi_xy[0])
    ax.set_ylim(lo_xy[1], hi_xy[1])
    ax.set_title(title or f"{scene.source} {scene.id}  t = {t} ({t * scene.dt:.1f} s)", fontsize=10)


def _figure(size_in: float, colorbar: bool):
    """A scene picture's figure and axes: square data, metres on both axes, fixed margins in inches (not
    tight_layout: measuring every tick label took 60 % of a picture's time), the mode-probability colour
    bar with ``colorbar``."""
    fig, ax = plt.subplots(figsize=(size_in + 1.2, size_in), dpi=100)
    ax.set_facecolor("white")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    w, h = fig.get_size_inches()
    right = 0.85 if colorbar else 0.2                                   # the colour bar's ticks and label
    fig.subplots_adjust(left=0.75 / w, right=1 - right / w, bottom=0.5 / h, top=1 - 0.3 / h)
    if colorbar:
        sm = plt.cm.ScalarMappable(cmap=matplotlib.colormaps[PROB_CMAP], norm=matplotlib.colors.Normalize(0.0, 1.0))
        fig.colorbar(sm, ax=ax, fraction=0.04, pad=0.02, label="mode probability")
    return fig, ax


def scene_figure(scene: Scene, t: int, predictions: dict | None = None, title: str = "", margin_m: float = 15.0,
                 history_steps: int = 10, size_in: float = 7.0, extent=None):
    """A world-frame picture of ``scene`` at step ``t``: drivable area, crosswalks and lane centre
    lines; every actor valid at t as its box with its last ``history_steps`` positions; for each
    predicted actor (``predictions``: ``track_id`` (N,), ``traj`` (N, M, H, 2) world frame, ``probs``
    (N, M), as :meth:`mtp.run.predict.Predictor.predict` returns them) its modes coloured by
    probability and, where the scene has it, its ground-truth future in green. Axes in metres of the
    source's frame. Returns the matplotlib figure (close it after use); :class:`SceneCanvas` draws many."""
    fig, ax = _figure(size_in, predictions is not None)
    _draw(ax, scene, t, predictions, title, margin_m, history_steps, extent)
    return fig


class SceneCanvas:
    """One figure for many :func:`scene_figure` pictures with predictions: its axes, colour bar and ticks are
    built once and each picture's artists removed after it (an evaluation draws one per picked sample; a
    figure a picture spent a third of its time building itself). ``picture(...)`` takes scene_figure's
    arguments and returns the (H, W, 3) uint8 RGB pixels."""

    def __init__(self, size_in: float = 7.0):
        self.fig, self.ax = _figure(size_in, colorbar=True)

    def picture(self, scene: Scene, t: int, predictions: dict, title: str = "", margin_m: float = 15.0,
                history_steps: int = 10, extent=None) -> np.ndarray:
        ax = self.ax
        try:
            _draw(ax, scene, t, predictions, title, margin_m, history_steps, extent)
            return figure_rgb(self.fig)
        finally:
            for artist in [*ax.collections, *ax.lines]:
                artist.remove()
            if ax.get_legend() is not None:
                ax.get_legend().remove()

    def close(self) -> None:
        plt.close(self.fig)


def figure_rgb(fig) -> np.ndarray:
    """The (H, W, 3) uint8 RGB pixels of a drawn matplotlib figure."""
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()


def write_gif(path, frames: list[np.ndarray], fps: float = 5.0) -> None:
    """Atomic animated GIF of equally sized RGB frames (Pillow, which matplotlib brings)."""
    from PIL import Image

    if not frames:
        raise ValueError(f"{path}: no frames to write")
    images = [Image.fromarray(f) for f in frames]
    buf = io.BytesIO()
    images[0].save(buf, format="GIF", save_all=True, append_images=images[1:], duration=int(round(1000 / fps)),
                   loop=0)
    atomic_write_bytes(Path(path), [buf.getvalue()])
