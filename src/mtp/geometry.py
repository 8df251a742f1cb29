"""Frames, transforms and trajectory math shared by every stage (the bottom layer: imports nothing of mtp).

- World/actor frames and 2-D transforms (numpy): :func:`actor_from_world`, :func:`transform_points`, polylines,
  oriented boxes.
- Trajectory math (torch) used by losses, metrics and calibration alike: :func:`ade_per_mode`,
  :func:`last_valid_index`, :func:`endpoint_angle`.

Shapes: ``traj`` (B, M, H, 2), ``future`` (B, H, 2), ``mask`` (B, H) True where the ground truth is
valid; positions in the actor frame at t, metres. torch is imported by the functions that use it, so
the numpy half (what the readers, samples and rasters need) imports no torch: a config check stays fast.
"""
from __future__ import annotations

import numpy as np
from typing import TYPE_CHECKING

if TYPE_CHECKING:          # annotations only: the functions import torch themselves
    import torch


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


def lane_sides(line: np.ndarray, half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """The (P, 2) polyline shifted ``half_width`` metres to its left and to its right, along the vertex
    normals (central differences inside, one-sided at the ends): a lane's boundaries from its centre line."""
    line = np.asarray(line, np.float64)
    if len(line) < 2:
        return line.copy(), line.copy()
    t = np.empty_like(line)
    t[1:-1] = line[2:] - line[:-2]
    t[0], t[-1] = line[1] - line[0], line[-1] - line[-2]
    n = np.stack([-t[:, 1], t[:, 0]], axis=1) * (half_width / np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-9))[:, None]
    return line + n, line - n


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


def valid_mask(future: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    """(B, H) bool: ``mask``, or all True when there is none."""
    import torch

    return torch.ones(future.shape[:2], dtype=torch.bool, device=future.device) if mask is None else mask.bool()


def ade_per_mode(traj: torch.Tensor, future: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(B, M) mean over valid steps of ||tau_h - tau~_mh||; 0 for a sample with no valid step."""
    import torch

    m = valid_mask(future, mask).to(traj.dtype)                       # (B, H)
    err = torch.linalg.vector_norm(traj - future[:, None], dim=-1)  # (B, M, H)
    return (err * m[:, None]).sum(-1) / m.sum(-1, keepdim=True).clamp(min=1.0)


def last_valid_index(mask: torch.Tensor) -> torch.Tensor:
    """(B,) index of the last True per row (0 when none)."""
    import torch

    H = mask.shape[1]
    idx = torch.arange(H, device=mask.device).expand_as(mask)
    return torch.where(mask.bool(), idx, torch.zeros_like(idx)).amax(dim=1)


def endpoint_angle(traj: torch.Tensor, future: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(B, M) unsigned angle (radians, [0, pi]) between the last valid ground-truth point and
    each mode's point at the same step, both seen from the actor (the origin). 0 when either
    point is at the origin (as nuscenes-devkit)."""
    import torch

    last = last_valid_index(valid_mask(future, mask))
    b = torch.arange(future.shape[0], device=future.device)
    gt = future[b, last]                                          # (B, 2)
    pred = traj[b, :, last]                                       # (B, M, 2)
    dot = (pred * gt[:, None]).sum(-1)
    norms = torch.linalg.vector_norm(pred, dim=-1) * torch.linalg.vector_norm(gt, dim=-1)[:, None]
    cos = torch.where(norms > 1e-12, dot / norms.clamp(min=1e-12), torch.ones_like(dot))
    return torch.arccos(cos.clamp(-1.0, 1.0))


def constant_velocity(speed: torch.Tensor, times: torch.Tensor) -> torch.Tensor:
    """The constant-velocity rollout (B, H, 2) of speeds ``speed`` (B,) m/s held along +x of each
    actor's frame at ``times`` (H,) seconds after t (``baseline=cv``'s trajectory)."""
    import torch

    along = speed.float()[:, None] * times[None, :]
    return torch.stack([along, torch.zeros_like(along)], -1)
