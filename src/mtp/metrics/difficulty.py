"""Difficulty slices: errors bucketed by how badly the constant-velocity rollout does on a sample.

UniTraj (ECCV 2024) buckets samples by the error of a Kalman filter's prediction at 6 s ("Kalman
difficulty"); ours uses the constant-velocity rollout of the state every sample carries (speed
along the actor's heading at t, the ``baseline=cv`` row), so a bucket says how far the actor's
future strays from "keep going straight at this speed", and the table shows where a learned model
earns its keep (the hard buckets) and where it merely has to match CV (the easy ones).

Per sample: ``cv_fde`` = ``‖τ̃_last − (v·t_last, 0)‖`` at the last valid ground-truth step
(metres, actor frame at t), bucketed by ``edges`` (metres; default 2, 5, 10: four buckets). The
model is scored with the paper's selected mode (:func:`~mtp.metrics.trajectory.select_mode`), CV
beside it. UniTraj's own buckets are 0–30, 30–60, > 60 of its Kalman error (``edges=[30, 60]``).
"""
from __future__ import annotations

import torch
from torchmetrics import Metric

from mtp.geometry import ade_per_mode, constant_velocity, last_valid_index
from mtp.metrics.trajectory import select_mode


def bucket_names(edges) -> list[str]:
    """``["<2 m", "2–5 m", …, "≥10 m"]`` for ``edges`` (2, 5, 10)."""
    e = [f"{x:g}" for x in edges]
    return [f"<{e[0]} m"] + [f"{a}–{b} m" for a, b in zip(e, e[1:])] + [f"≥{e[-1]} m"]


class DifficultySlices(Metric):
    """Selected-mode ADE / FDE of the model and of constant velocity per CV-difficulty bucket.

    ``update(traj (B, M, H, 2), logits (B, M), future (B, H, 2), mask (B, H), state (B, 3))``: the
    state's speed (m/s, ``state[:, 0]``) gives the CV rollout ``(v·(h+1)·dt, 0)`` at step h.
    ``compute()`` -> ``{"edges_m": [...], "buckets": {name: {samples, share, ade, fde, cv_ade,
    cv_fde}}}`` (errors in metres; None for an empty bucket). Sum/count states: exact under DDP."""

    full_state_update = False

    def __init__(self, edges=(2.0, 5.0, 10.0), min_prob: float = 0.2, dt: float = 0.1, **kwargs):
        super().__init__(**kwargs)
        edges = [float(x) for x in edges]
        if not edges or any(b <= a for a, b in zip(edges, edges[1:])) or edges[0] <= 0:
            raise ValueError(f"metrics.difficulty.edges must be increasing positive metres, got {edges}")
        self.edges, self.min_prob, self.dt = edges, min_prob, dt
        self.names = bucket_names(edges)
        # rows: samples, model ADE, model FDE, CV ADE, CV FDE (sums) per bucket
        self.add_state("sums", torch.zeros(5, len(self.names), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, traj: torch.Tensor, logits: torch.Tensor, future: torch.Tensor, mask: torch.Tensor,
               state: torch.Tensor) -> None:
        traj, future, mask = traj.float(), future.float(), mask.bool()
        B, M, H, _ = traj.shape
        keep = mask.any(dim=1)
        if not keep.any():
            return
        traj, future, mask, state, logits = traj[keep], future[keep], mask[keep], state[keep], logits[keep]
        b = torch.arange(len(traj), device=traj.device)
        times = torch.arange(1, H + 1, device=traj.device, dtype=torch.float32) * self.dt
        cv = constant_velocity(state[:, 0], times)                                  # (B, H, 2)
        last = last_valid_index(mask)
        cv_ade = ade_per_mode(cv[:, None], future, mask)[:, 0]
        cv_fde = torch.linalg.vector_norm(cv[b, last] - future[b, last], dim=-1)
        ade = ade_per_mode(traj, future, mask)                                      # (B, M)
        chosen, _ = select_mode(logits.float().softmax(dim=1), ade, self.min_prob)
        fde = torch.linalg.vector_norm(traj[b, chosen, last] - future[b, last], dim=-1)
        bucket = torch.bucketize(cv_fde, torch.tensor(self.edges, device=traj.device, dtype=cv_fde.dtype), right=True)
        slot = torch.nn.functional.one_hot(bucket, len(self.names)).to(torch.float64)   # (B, K)
        vals = torch.stack([torch.ones_like(cv_fde), ade[b, chosen], fde, cv_ade, cv_fde]).to(torch.float64)
        self.sums += vals @ slot

    def compute(self) -> dict:
        n = self.sums[0]
        total = float(n.sum())
        out = {}
        for k, name in enumerate(self.names):
            c = float(n[k])
            mean = (lambda row: float(self.sums[row, k] / c) if c else None)  # noqa: E731
            out[name] = {"samples": int(c), "share": c / total if total else 0.0, "ade": mean(1), "fde": mean(2),
                         "cv_ade": mean(3), "cv_fde": mean(4)}
        return {"edges_m": list(self.edges), "buckets": out}
