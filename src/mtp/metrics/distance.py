"""Distance functions: which mode m* of a prediction matches the ground truth best.

The MTP loss trains m* (``loss/distance=displacement|angle``, nested under ``loss=mtp_*``) and the
mode calibration scores how often each probability's mode is m*, with the same function.

Shapes: ``traj`` (B, M, H, 2), ``future`` (B, H, 2), ``mask`` (B, H) True where valid; actor frame
at t, metres. ``forward`` returns (B,) int64 mode indices.
"""
from __future__ import annotations

import math

import torch
from torch import nn

from mtp.geometry import ade_per_mode, endpoint_angle


class Distance(nn.Module):
    """Base of every distance function. ``label`` is the name its config gives it for table rows
    (``MTP-${loss.distance.label}``); it changes nothing else."""

    def __init__(self, label: str | None = None):
        super().__init__()
        self.label = label

    def forward(self, traj: torch.Tensor, future: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
        raise NotImplementedError


class DisplacementDistance(Distance):
    """m* = the mode with the smallest average displacement."""

    def forward(self, traj, future, mask=None) -> torch.Tensor:
        return ade_per_mode(traj, future, mask).argmin(dim=1)


class AngleDistance(Distance):
    """The paper's angle matching: modes whose end point is within ``threshold_deg`` of the
    ground truth's (seen from the actor) are candidates and the smallest average displacement
    among them wins; with no candidate, the smallest angle wins (deterministic, unlike
    nuscenes-devkit's random pick). ``threshold_deg=180`` is displacement matching."""

    def __init__(self, threshold_deg: float = 5.0, label: str | None = None):
        super().__init__(label)
        if not 0.0 <= threshold_deg <= 180.0:
            raise ValueError(f"loss.distance.threshold_deg must be in [0, 180], got {threshold_deg}")
        self.threshold = math.radians(threshold_deg)

    def forward(self, traj, future, mask=None) -> torch.Tensor:
        angle = endpoint_angle(traj, future, mask)
        ade = ade_per_mode(traj, future, mask)
        candidate = angle <= self.threshold + 1e-7
        best = torch.where(candidate, ade, torch.full_like(ade, float("inf"))).argmin(dim=1)
        return torch.where(candidate.any(dim=1), best, angle.argmin(dim=1))
