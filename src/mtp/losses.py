"""The paper's losses over a prediction dict (see :class:`mtp.models.head.MultiModalHead`).

Shapes: ``traj`` (B, M, H, 2), ``logits`` (B, M), ``future`` (B, H, 2), ``mask`` (B, H) (True where
the ground truth is valid; invalid points are left out of every loss). All positions in the
actor frame at t, metres. Each loss returns a dict whose ``loss`` is the batch mean.

- :class:`MixtureOfExpertsLoss` (``me``): sum_m p_m ADE_m.
- :class:`MDNLoss` (``mdn``): -log sum_m p_m prod_h N(tau_h | mu_mh, Sigma_mh), full 2x2 covariances.
- :class:`MTPLoss` (``mtp_disp`` / ``mtp_angle``): CE(m*) + alpha ADE(m*), m* by a distance function.

The single-trajectory predictor (STP) is any of them with M = 1.
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn


def _mask(future: torch.Tensor, mask: torch.Tensor | None) -> torch.Tensor:
    return torch.ones(future.shape[:2], dtype=torch.bool, device=future.device) if mask is None else mask.bool()


def ade_per_mode(traj: torch.Tensor, future: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(B, M) mean over valid steps of ||tau_h - tau~_mh||; 0 for a sample with no valid step."""
    m = _mask(future, mask).to(traj.dtype)                       # (B, H)
    err = torch.linalg.vector_norm(traj - future[:, None], dim=-1)  # (B, M, H)
    return (err * m[:, None]).sum(-1) / m.sum(-1, keepdim=True).clamp(min=1.0)


def last_valid_index(mask: torch.Tensor) -> torch.Tensor:
    """(B,) index of the last True per row (0 when none)."""
    H = mask.shape[1]
    idx = torch.arange(H, device=mask.device).expand_as(mask)
    return torch.where(mask.bool(), idx, torch.zeros_like(idx)).amax(dim=1)


def endpoint_angle(traj: torch.Tensor, future: torch.Tensor, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(B, M) unsigned angle (radians, [0, pi]) between the last valid ground-truth point and
    each mode's point at the same step, both seen from the actor (the origin). 0 when either
    point is at the origin (as nuscenes-devkit)."""
    last = last_valid_index(_mask(future, mask))
    b = torch.arange(future.shape[0], device=future.device)
    gt = future[b, last]                                          # (B, 2)
    pred = traj[b, :, last]                                       # (B, M, 2)
    dot = (pred * gt[:, None]).sum(-1)
    norms = torch.linalg.vector_norm(pred, dim=-1) * torch.linalg.vector_norm(gt, dim=-1)[:, None]
    cos = torch.where(norms > 1e-12, dot / norms.clamp(min=1e-12), torch.ones_like(dot))
    return torch.arccos(cos.clamp(-1.0, 1.0))


class DisplacementDistance(nn.Module):
    """m* = the mode with the smallest average displacement."""

    def forward(self, traj, future, mask=None) -> torch.Tensor:
        return ade_per_mode(traj, future, mask).argmin(dim=1)


class AngleDistance(nn.Module):
    """The paper's angle matching: modes whose end point is within ``threshold_deg`` of the
    ground truth's (seen from the actor) are candidates and the smallest average displacement
    among them wins; with no candidate, the smallest angle wins (deterministic, unlike
    nuscenes-devkit's random pick). ``threshold_deg=180`` is displacement matching."""

    def __init__(self, threshold_deg: float = 5.0):
        super().__init__()
        if not 0.0 <= threshold_deg <= 180.0:
            raise ValueError(f"loss.distance.threshold_deg must be in [0, 180], got {threshold_deg}")
        self.threshold = math.radians(threshold_deg)

    def forward(self, traj, future, mask=None) -> torch.Tensor:
        angle = endpoint_angle(traj, future, mask)
        ade = ade_per_mode(traj, future, mask)
        candidate = angle <= self.threshold + 1e-7
        best = torch.where(candidate, ade, torch.full_like(ade, float("inf"))).argmin(dim=1)
        return torch.where(candidate.any(dim=1), best, angle.argmin(dim=1))


class MTPLoss(nn.Module):
    """Winner takes all: CE(logits, m*) + alpha * ADE(m*). Only the winning mode's trajectory
    gets a gradient; every logit does."""

    def __init__(self, distance: nn.Module | None = None, alpha: float = 1.0):
        super().__init__()
        self.distance = distance if distance is not None else DisplacementDistance()
        self.alpha = alpha

    def forward(self, pred: dict, future: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        traj, logits = pred["traj"], pred["logits"]
        with torch.no_grad():
            best = self.distance(traj, future, mask)
        b = torch.arange(traj.shape[0], device=traj.device)
        regression = ade_per_mode(traj[b, best][:, None], future, mask)[:, 0]
        classification = F.cross_entropy(logits, best, reduction="none")
        loss = classification + self.alpha * regression
        return {"loss": loss.mean(), "classification": classification.mean(), "regression": regression.mean(),
                "best_mode": best}


class MixtureOfExpertsLoss(nn.Module):
    """Expected displacement: sum_m softmax(logits)_m ADE_m."""

    def forward(self, pred: dict, future: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        ade = ade_per_mode(pred["traj"], future, mask)
        loss = (pred["logits"].softmax(dim=1) * ade).sum(dim=1)
        return {"loss": loss.mean(), "best_mode": ade.argmin(dim=1).detach()}


LOG_SIGMA_RANGE = (-5.0, 5.0)   # sigma in [7 mm, 148 m]
MAX_RHO = 0.99


def covariance(params: torch.Tensor):
    """(..., 3) raw head outputs -> (sigma_x, sigma_y, rho), a valid 2x2 covariance by construction:
    sigmas = exp(clamped log), rho = 0.99 tanh(raw)."""
    log_sx = params[..., 0].clamp(*LOG_SIGMA_RANGE)
    log_sy = params[..., 1].clamp(*LOG_SIGMA_RANGE)
    return log_sx, log_sy, MAX_RHO * torch.tanh(params[..., 2])


def gaussian_log_prob(err: torch.Tensor, params: torch.Tensor) -> torch.Tensor:
    """log N(err | 0, Sigma) for (..., 2) errors and (..., 3) raw covariance parameters."""
    log_sx, log_sy, rho = covariance(params)
    zx, zy = err[..., 0] * torch.exp(-log_sx), err[..., 1] * torch.exp(-log_sy)
    one_m_r2 = 1.0 - rho * rho
    maha = (zx * zx - 2.0 * rho * zx * zy + zy * zy) / one_m_r2
    return -math.log(2 * math.pi) - log_sx - log_sy - 0.5 * torch.log(one_m_r2) - 0.5 * maha


class MDNLoss(nn.Module):
    """Negative log-likelihood of a Gaussian mixture over whole trajectories, in log space."""

    needs_covariance = True

    def forward(self, pred: dict, future: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        traj, logits, cov = pred["traj"], pred["logits"], pred["cov"]
        m = _mask(future, mask).to(traj.dtype)
        logp = gaussian_log_prob(future[:, None] - traj, cov)         # (B, M, H)
        log_traj = (logp * m[:, None]).sum(-1)                         # prod over valid h
        nll = -torch.logsumexp(F.log_softmax(logits, dim=1) + log_traj, dim=1)
        return {"loss": nll.mean(), "best_mode": log_traj.argmax(dim=1).detach()}
