"""Small frame and polyline helpers shared by sources, sample cutting and rendering."""
from __future__ import annotations

import numpy as np


def wrap_angle(a):
    """Wrap radians to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def actor_from_world(position: np.ndarray, heading: float) -> np.ndarray:
    """3x3 homogeneous transform taking world points into the actor frame.

    Actor frame: origin at ``position`` (box centroid), +x along ``heading``, +y to the left.
    """
    c, s = np.cos(heading), np.sin(heading)
    x, y = position
    return np.array([[c, s, -(c * x + s * y)],
                     [-s, c, s * x - c * y],
                     [0.0, 0.0, 1.0]])


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Apply a 3x3 homogeneous 2-D transform to (..., 2) points."""
    return points @ matrix[:2, :2].T + matrix[:2, 2]


def polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())


def resample_polyline(points: np.ndarray, spacing: float) -> np.ndarray:
    """Resample a (P, 2) polyline at ~``spacing`` metres, keeping both end points."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    n = max(int(np.ceil(s[-1] / spacing)), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.stack([np.interp(t, s, points[:, 0]), np.interp(t, s, points[:, 1])], axis=1)


def box_corners(center: np.ndarray, heading: np.ndarray, length: np.ndarray, width: np.ndarray) -> np.ndarray:
    """Corners of oriented boxes: (..., 2) centres, (...) headings and sizes -> (..., 4, 2)."""
    c, s = np.cos(heading)[..., None], np.sin(heading)[..., None]
    hl, hw = (0.5 * np.asarray(length))[..., None], (0.5 * np.asarray(width))[..., None]
    sx = np.array([1.0, 1.0, -1.0, -1.0])
    sy = np.array([1.0, -1.0, -1.0, 1.0])
    dx = sx * hl
    dy = sy * hw
    x = center[..., 0:1] + c * dx - s * dy
    y = center[..., 1:2] + s * dx + c * dy
    return np.stack([x, y], axis=-1)
