"""The paper's losses over a prediction dict (see :class:`mtp.models.head.MultiModalHead`).

Shapes: ``traj`` (B, M, H, 2), ``logits`` (B, M), ``future`` (B, H, 2), ``mask`` (B, H) (True where
the ground truth is valid; invalid points are left out of every loss). All positions in the
actor frame at t, metres.

Every loss subclasses :class:`Loss`: it declares the head outputs it reads (``outputs``; the
model sizes its head from them) and returns ``{"loss": batch mean, "best_mode": (B,) int64, …}``.
Adding a loss is one class here (or anywhere importable) plus one ``conf/loss/<name>.yaml`` with its
``_target_`` and the ``label`` its table rows carry.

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

from mtp.geometry import ade_per_mode, valid_mask
from mtp.metrics.distance import DisplacementDistance, Distance

HEAD_OUTPUTS = ("traj", "logits", "cov")   # what :class:`mtp.models.head.MultiModalHead` can produce


class Loss(nn.Module):
    """Base of every loss. ``outputs``: the head outputs ``forward`` reads (from
    :data:`HEAD_OUTPUTS`); ``label``: the row name its config gives (``ME``, ``MTP-angle``, …), used
    by nothing but tables and figures."""

    outputs: tuple[str, ...] = ("traj", "logits")

    def __init__(self, label: str | None = None):
        super().__init__()
        self.label = label
        unknown = sorted(set(self.outputs) - set(HEAD_OUTPUTS))
        if unknown:
            raise ValueError(f"{type(self).__name__}.outputs: the head has no {unknown} (it has {list(HEAD_OUTPUTS)})")

    def forward(self, pred: dict, future: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        """``pred``: the head's dict (at least ``outputs``). Returns ``loss`` and ``best_mode``."""
        raise NotImplementedError


class MTPLoss(Loss):
    """Winner takes all: CE(logits, m*) + alpha * ADE(m*). Only the winning mode's trajectory
    gets a gradient; every logit does."""

    def __init__(self, distance: Distance | None = None, alpha: float = 1.0, label: str | None = None):
        super().__init__(label)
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


class MixtureOfExpertsLoss(Loss):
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


class MDNLoss(Loss):
    """Negative log-likelihood of a Gaussian mixture over whole trajectories, in log space."""

    outputs = ("traj", "logits", "cov")

    def forward(self, pred: dict, future: torch.Tensor, mask: torch.Tensor | None = None) -> dict:
        traj, logits, cov = pred["traj"], pred["logits"], pred["cov"]
        m = valid_mask(future, mask).to(traj.dtype)
        logp = gaussian_log_prob(future[:, None] - traj, cov)         # (B, M, H)
        log_traj = (logp * m[:, None]).sum(-1)                         # prod over valid h
        nll = -torch.logsumexp(F.log_softmax(logits, dim=1) + log_traj, dim=1)
        return {"loss": nll.mean(), "best_mode": log_traj.argmax(dim=1).detach()}
