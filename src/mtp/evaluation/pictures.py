"""Drawing on rasters through the render context, and image grids."""
from __future__ import annotations

import cv2
import numpy as np

from mtp.data.raster import SHIFT, RenderContext
from mtp.geometry import transform_points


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
    from pathlib import Path

    from mtp.data.store import atomic_write_bytes

    ok, buf = cv2.imencode(".png", rgb[..., ::-1])
    if not ok:
        raise ValueError(f"{path}: PNG encoding failed")
    atomic_write_bytes(Path(path), [buf.tobytes()])
