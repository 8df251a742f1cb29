"""Trajectory metrics as torchmetrics with sum/count states, exact under DDP.

Mode selection as in the paper: modes with probability below ``min_prob`` (0.2) are dropped
and the remaining mode with the lowest average displacement is scored; when every mode is
below the threshold the most probable mode is scored and the fallback is counted.
"""
from __future__ import annotations

import torch
from torchmetrics import Metric

from mtp.losses import ade_per_mode


def select_mode(probs: torch.Tensor, ade: torch.Tensor, min_prob: float = 0.2):
    """(B, M) probabilities and ADEs -> (B,) scored mode and (B,) bool fallback flag."""
    keep = probs >= min_prob
    best = torch.where(keep, ade, torch.full_like(ade, float("inf"))).argmin(dim=1)
    fallback = ~keep.any(dim=1)
    return torch.where(fallback, probs.argmax(dim=1), best), fallback


class DisplacementErrors(Metric):
    """Displacement error per horizon step of the selected mode, masked by future validity.

    ``compute()`` gives ``ade`` (mean over all valid points), ``fde`` (last step), ``at_1s``
    (step index 9) and the fallback rate, in metres.
    """

    full_state_update = False

    def __init__(self, horizon: int, min_prob: float = 0.2, **kwargs):
        super().__init__(**kwargs)
        self.horizon, self.min_prob = horizon, min_prob
        self.add_state("err_sum", torch.zeros(horizon, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros(horizon, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("samples", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("fallbacks", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, traj: torch.Tensor, logits: torch.Tensor, future: torch.Tensor, mask: torch.Tensor) -> None:
        traj, future = traj.float(), future.float()
        idx, fallback = select_mode(logits.float().softmax(dim=1), ade_per_mode(traj, future, mask), self.min_prob)
        chosen = traj[torch.arange(len(idx), device=traj.device), idx]               # (B, H, 2)
        m = mask.to(torch.float64)
        err = torch.linalg.vector_norm(chosen - future, dim=-1).to(torch.float64) * m
        self.err_sum += err.sum(0)
        self.count += m.sum(0)
        self.samples += len(idx)
        self.fallbacks += fallback.sum()

    def compute(self) -> dict[str, torch.Tensor]:
        per_step = self.err_sum / self.count.clamp(min=1)
        out = {"ade": self.err_sum.sum() / self.count.sum().clamp(min=1), "fde": per_step[-1],
               "fallback_rate": self.fallbacks / self.samples.clamp(min=1)}
        if self.horizon > 9:
            out["at_1s"] = per_step[9]
        return out
