"""Kinematic baselines: the tracker's state at t propagated over the horizon.

The paper's "UKF" baseline is its tracker's current state propagated forward with a kinematic
model. Ours (:class:`CTRA`, ``baseline=ukf``) propagates the state every sample carries — speed v,
acceleration a and heading-change rate ω, estimated by the tracker (synthetic world) or from the
track (AV2) — with the constant turn rate and acceleration model:

    v(t) = max(v + a·t, 0)   (vehicles brake to a stop, they do not reverse)
    ψ(t) = ω·t
    x(t) = ∫ v cos ψ,  y(t) = ∫ v sin ψ   (actor frame at t: the actor starts at the origin facing +x)

integrated with the trapezoid rule on ``substeps`` sub-steps per 0.1 s. :class:`ConstantVelocity`
(``baseline=cv``) keeps v and the heading. Both return one mode with probability 1, in the head's
output format.
"""
from __future__ import annotations

import torch
from torch import nn


class CTRA(nn.Module):
    """``forward(raster, state (B, 3))`` -> ``traj`` (B, 1, H, 2), ``logits`` (B, 1)."""

    modes = 1

    def __init__(self, horizon: int, dt: float = 0.1, substeps: int = 10, use_acceleration: bool = True,
                 use_turn_rate: bool = True):
        super().__init__()
        if horizon < 1 or dt <= 0 or substeps < 1:
            raise ValueError(f"baseline needs horizon >= 1, dt > 0, substeps >= 1 (got {horizon}, {dt}, {substeps})")
        self.horizon, self.dt, self.substeps = horizon, dt, substeps
        self.use_acceleration, self.use_turn_rate = use_acceleration, use_turn_rate

    def forward(self, raster: torch.Tensor | None, state: torch.Tensor) -> dict[str, torch.Tensor]:
        state = state.to(torch.float64)
        v0, a, w = state[:, 0:1], state[:, 1:2], state[:, 2:3]
        if not self.use_acceleration:
            a = torch.zeros_like(a)
        if not self.use_turn_rate:
            w = torch.zeros_like(w)
        n = self.horizon * self.substeps
        step = self.dt / self.substeps
        t = torch.arange(n + 1, dtype=torch.float64, device=state.device) * step        # (n + 1,)
        v = (v0 + a * t).clamp(min=0.0)                                                   # (B, n + 1)
        psi = w * t
        vel = torch.stack([v * torch.cos(psi), v * torch.sin(psi)], dim=-1)              # (B, n + 1, 2)
        pos = torch.cumsum(0.5 * (vel[:, 1:] + vel[:, :-1]) * step, dim=1)                # (B, n, 2)
        traj = pos[:, self.substeps - 1::self.substeps]                                   # (B, H, 2)
        return {"traj": traj.to(torch.float32)[:, None], "logits": state.new_zeros(len(state), 1, dtype=torch.float32)}


class ConstantVelocity(CTRA):
    """Speed and heading at t held over the horizon."""

    def __init__(self, horizon: int, dt: float = 0.1):
        super().__init__(horizon, dt, substeps=1, use_acceleration=False, use_turn_rate=False)


BASELINES = {"ukf": CTRA, "cv": ConstantVelocity}   # by the names conf/baseline/ and lane_fallback use


def create_baseline(name: str, horizon: int, dt: float = 0.1) -> nn.Module:
    """A baseline by name (``ukf`` / ``cv``) with its default settings."""
    if name not in BASELINES:
        raise ValueError(f"unknown baseline '{name}'; one of {', '.join(BASELINES)}")
    return BASELINES[name](horizon=horizon, dt=dt)
