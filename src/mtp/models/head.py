"""The M-mode head: pooled features ⊕ normalised state -> MLP -> trajectories and logits."""
from __future__ import annotations

import torch
from torch import nn


class MultiModalHead(nn.Module):
    """(B, F) features and (B, S) normalised state -> a prediction dict.

    ``traj``   (B, M, H, 2): positions in the actor frame at t, metres.
    ``logits`` (B, M): mode scores; probabilities are ``softmax(logits)``, taken where needed.
    ``cov``    (B, M, H, 3), only with ``covariance=True`` (MDN): raw parameters of a 2x2
               covariance per point, turned into a valid one by :func:`mtp.models.losses.covariance`.

    Outputs per actor: (2H + 1) M as in the paper, plus 3HM for MDN.

    Mode fan: the trajectory outputs start (through the output bias) as M straight lines at
    ``fan_speed`` m/s, headings spread evenly over ±``fan_deg`` (M = 1: straight ahead). With
    every mode starting alike, winner-takes-all losses hand every future to the same mode and
    the others never train (``tests/test_overfit.py``: identical inputs, two futures, M = 2; from
    a zero-bias init a mode was lost for 4 of 8 seeds with the angle distance and 7 of 8 with
    displacement; with the fan, for none). ``fan_deg=0, fan_speed=0`` is that plain init.
    """

    def __init__(self, in_features: int, state_dim: int, modes: int, horizon: int, hidden=(512,),
                 dropout: float = 0.0, covariance: bool = False, fan_deg: float = 30.0, fan_speed: float = 5.0,
                 dt: float = 0.1):
        super().__init__()
        if modes < 1:
            raise ValueError(f"modes must be >= 1, got {modes}")
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon}")
        self.modes, self.horizon, self.covariance, self.dt = modes, horizon, covariance, dt
        layers, width = [], in_features + state_dim
        for h in hidden:
            layers += [nn.Linear(width, h), nn.ReLU(inplace=True)] + ([nn.Dropout(dropout)] if dropout else [])
            width = h
        self.mlp = nn.Sequential(*layers)
        self.num_outputs = (2 * horizon + 1) * modes + (3 * horizon * modes if covariance else 0)
        self.out = nn.Linear(width, self.num_outputs)
        with torch.no_grad():
            self.out.bias[: 2 * horizon * modes] = self.fan(modes, horizon, fan_deg, fan_speed, dt).flatten()

    @staticmethod
    def fan(modes: int, horizon: int, fan_deg: float, speed: float, dt: float) -> torch.Tensor:
        """(M, H, 2) straight trajectories at ``speed`` with headings over ±``fan_deg``."""
        angles = torch.deg2rad(torch.linspace(-fan_deg, fan_deg, modes)) if modes > 1 else torch.zeros(1)
        dist = speed * dt * torch.arange(1, horizon + 1, dtype=torch.float32)
        return dist[None, :, None] * torch.stack([angles.cos(), angles.sin()], -1)[:, None, :]

    def forward(self, features: torch.Tensor, state: torch.Tensor) -> dict[str, torch.Tensor]:
        y = self.out(self.mlp(torch.cat([features, state], dim=1)))
        B, M, H = y.shape[0], self.modes, self.horizon
        out = {"traj": y[:, : 2 * H * M].reshape(B, M, H, 2), "logits": y[:, 2 * H * M: (2 * H + 1) * M]}
        if self.covariance:
            out["cov"] = y[:, (2 * H + 1) * M:].reshape(B, M, H, 3)
        return out
