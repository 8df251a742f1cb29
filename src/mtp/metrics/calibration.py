"""Calibration of predicted mode probabilities, as torchmetrics with histogram states.

Shapes: ``traj`` (B, M, H, 2) actor frame at t (metres), ``logits`` (B, M), ``future`` (B, H, 2),
``mask`` (B, H), ``maneuver`` (B,) 0 left / 1 straight / 2 right, ``maneuver_probs`` (B, 3) the
generator's true probabilities (NaN rows for real data).

- :class:`ModeCalibration` (the paper's calibration figure): every mode's probability goes into
  one of ``bins`` equal bins on [0, 1]; a bin's *frequency* is how often its modes are the
  best-matching mode m* under the model's own distance function. ECE = Σ_b n_b/N |conf_b − freq_b|.
  With a temperature grid it also scores softmax(logits / T) for every T of the grid (the mean
  negative log-likelihood of m* and the ECE), streaming, so ``temperature.fitted`` — the T of least
  NLL, the temperature scaling of Guo et al. 2017 — is what ``model.mode_temperature`` would need on
  these data (relative to the logits scored), and ``ece_at_fitted`` the ECE it would give here (on
  the same samples it was fitted on: fit on one place, score on another).
- :class:`ManeuverCalibration`: each mode is classified as a left turn / straight / right turn by
  its end heading (:func:`trajectory_maneuver`), P(maneuver) is the sum of its modes'
  probabilities, and that is compared with the labelled maneuver and, on the synthetic world,
  with the generator's true probabilities.
"""
from __future__ import annotations

import math

import torch
from torchmetrics import Metric

from mtp.data.scene import MANEUVER_NAMES as MANEUVERS
from mtp.metrics.distance import DisplacementDistance


def _bin(p: torch.Tensor, bins: int) -> torch.Tensor:
    return (p * bins).long().clamp(0, bins - 1)


def _ratio(num: torch.Tensor, den: torch.Tensor) -> list:
    """Per-bin mean; ``None`` for an empty bin (JSON-friendly)."""
    return [float(n / d) if d > 0 else None for n, d in zip(num.tolist(), den.tolist())]


def _ece(count: torch.Tensor, conf_sum: torch.Tensor, hit_sum: torch.Tensor) -> float | None:
    n = count.sum()
    if n == 0:
        return None
    return float(((conf_sum - hit_sum).abs()).sum() / n)  # Σ_b n_b/N |conf_b − freq_b|


def reliability(edges: list, count: torch.Tensor, conf_sum: torch.Tensor, hit_sum: torch.Tensor) -> dict:
    """The ``mode_calibration`` result from per-bin sums: predictions, their probabilities and their
    hits per bin (also how runs are pooled: add their sums, :func:`mtp.reporting.figures.pooled_calibration`)."""
    return {"bin_edges": list(edges), "count": [int(round(c)) for c in count.tolist()],
            "confidence": _ratio(conf_sum, count), "frequency": _ratio(hit_sum, count), 
            "ece": _ece(count, conf_sum, hit_sum)}


class ModeCalibration(Metric):
    """Reliability of mode probabilities against "this mode is the best match" (see module doc).
    ``distance``: the model's own (its loss's) distance function; None is displacement."""

    full_state_update = False

    def __init__(self, distance: torch.nn.Module | None = None, bins: int = 10, temperature_steps: int = 0,
                 temperature_range: tuple = (0.25, 4.0), **kwargs):
        super().__init__(**kwargs)
        if bins < 1:
            raise ValueError(f"metrics.mode_calibration.bins must be >= 1, got {bins}")
        self.distance, self.bins = distance if distance is not None else DisplacementDistance(), bins
        for name in ("count", "conf_sum", "hit_sum"):
            self.add_state(name, torch.zeros(bins, dtype=torch.float64), dist_reduce_fx="sum")
        lo, hi = (float(x) for x in temperature_range)
        if int(temperature_steps) < 0 or (int(temperature_steps) and not 0 < lo <= hi):
            raise ValueError("metrics.mode_calibration: temperature_steps must be >= 0 (0: no grid) and temperature_"
                             f"range 0 < low <= high, got {temperature_steps} over {list(temperature_range)}")
        steps = int(temperature_steps)
        grid = torch.logspace(math.log10(lo), math.log10(hi), steps, dtype=torch.float64) if steps > 1 \
            else torch.full((steps,), lo, dtype=torch.float64)
        self.register_buffer("grid", grid, persistent=False)              # (G,) temperatures, geometric
        self.add_state("t_nll", torch.zeros(steps, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("t_n", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        for name in ("t_count", "t_conf", "t_hit"):
            self.add_state(name, torch.zeros(steps, bins, dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, traj: torch.Tensor, logits: torch.Tensor, future: torch.Tensor, mask: torch.Tensor,
               mode_valid: torch.Tensor | None = None) -> None:
        """``mode_valid`` (B, M): modes that exist (a lane-following prediction has as many as the
        actor has candidate lanes); the others are not counted."""
        probs = logits.float().softmax(dim=1)
        best = self.distance(traj.float(), future.float(), mask.bool())                 # (B,)
        hit = torch.nn.functional.one_hot(best, probs.shape[1]).to(torch.float64)      # (B, M)
        weight = torch.ones_like(probs, dtype=torch.float64) if mode_valid is None else mode_valid.to(torch.float64)
        idx = _bin(probs, self.bins).flatten()
        p = probs.to(torch.float64).flatten() * weight.flatten()
        hit = hit * weight
        self.count.index_add_(0, idx, weight.flatten())
        self.conf_sum.index_add_(0, idx, p)
        self.hit_sum.index_add_(0, idx, hit.flatten())
        if len(self.grid):
            self._update_grid(logits, best, weight, hit)

    def _update_grid(self, logits: torch.Tensor, best: torch.Tensor, weight: torch.Tensor, hit: torch.Tensor) -> None:
        """softmax(logits / T) for every T of the grid: (G, B, M), modes that do not exist at -inf."""
        z = logits.to(torch.float64).masked_fill(weight == 0, float("-inf"))
        logp = (z[None] / self.grid[:, None, None]).log_softmax(dim=2)                  # (G, B, M)
        b = torch.arange(len(best), device=best.device)
        ok = weight[b, best] > 0                          # a best match among the modes that exist (lane following)
        self.t_nll += -logp[:, b[ok], best[ok]].sum(dim=1)
        self.t_n += ok.sum()
        probs = logp.exp() * weight[None]
        G = len(self.grid)
        idx = (_bin(probs, self.bins) + self.bins * torch.arange(G, device=probs.device)[:, None, None]).flatten()
        for state, values in ((self.t_count, weight[None].expand_as(probs)), (self.t_conf, probs),
                              (self.t_hit, hit[None].expand_as(probs))):
            state.view(-1).index_add_(0, idx, values.flatten())

    def compute(self) -> dict:
        edges = torch.linspace(0, 1, self.bins + 1).tolist()
        out = reliability(edges, self.count, self.conf_sum, self.hit_sum)
        if len(self.grid) and self.t_n > 0:
            nll = (self.t_nll / self.t_n).tolist()
            eces = [_ece(self.t_count[g], self.t_conf[g], self.t_hit[g]) for g in range(len(self.grid))]
            k = min(range(len(nll)), key=nll.__getitem__)
            out["temperature"] = {"grid": self.grid.tolist(), "nll": nll, "ece": eces, "fitted": float(self.grid[k]),
                                  "nll_at_fitted": nll[k], "ece_at_fitted": eces[k],
                                  "at_edge": k in (0, len(nll) - 1)}     # the grid may not hold the optimum
        return out

    @staticmethod
    def summary(result: dict) -> dict[str, float]:
        if result["ece"] is None:
            return {}
        out = {"mode_ece": result["ece"]}
        if "temperature" in result:
            out.update(mode_temperature=result["temperature"]["fitted"],
                       mode_ece_at_fitted=result["temperature"]["ece_at_fitted"])
        return out


def trajectory_maneuver(traj: torch.Tensor, threshold_deg: float = 30.0, lag: int = 5,
                        min_move_m: float = 0.5) -> torch.Tensor:
    """(..., H, 2) trajectories in the actor frame -> (...,) maneuver class (0 left, 1 straight,
    2 right) from the end heading: the direction of the last ``lag`` steps (or, if they move less
    than ``min_move_m``, of the end point seen from the actor; a trajectory that does not move at
    all is straight), against ±``threshold_deg`` — the rule the samples' labels use with the track
    heading."""
    end = traj[..., -1, :]
    seg = end - traj[..., max(traj.shape[-2] - 1 - lag, 0), :]
    use_seg = torch.linalg.vector_norm(seg, dim=-1, keepdim=True) >= min_move_m
    d = torch.where(use_seg, seg, end)
    heading = torch.atan2(d[..., 1], d[..., 0])
    heading = torch.where(torch.linalg.vector_norm(d, dim=-1) >= min_move_m, heading, torch.zeros_like(heading))
    thr = math.radians(threshold_deg)
    return torch.where(heading > thr, 0, torch.where(heading < -thr, 2, 1))


class ManeuverCalibration(Metric):
    """Predicted maneuver probabilities against labels and, where given, the true probabilities."""

    full_state_update = False

    def __init__(self, bins: int = 10, turn_threshold_deg: float = 30.0, **kwargs):
        super().__init__(**kwargs)
        self.bins, self.threshold = bins, turn_threshold_deg
        N = len(MANEUVERS)
        for name in ("count", "pred_sum", "label_sum", "truth_count", "truth_sum"):
            self.add_state(name, torch.zeros(N, bins, dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("abs_err_sum", torch.zeros(N, dtype=torch.float64), dist_reduce_fx="sum")

    @staticmethod
    def maneuver_probs(traj: torch.Tensor, logits: torch.Tensor, threshold_deg: float) -> torch.Tensor:
        """(B, 3) P(left), P(straight), P(right): the summed probabilities of each class's modes."""
        cls = trajectory_maneuver(traj.float(), threshold_deg)                           # (B, M)
        onehot = torch.nn.functional.one_hot(cls, len(MANEUVERS)).to(torch.float32)      # (B, M, 3)
        return torch.einsum("bm,bmn->bn", logits.float().softmax(dim=1), onehot)

    def update(self, traj: torch.Tensor, logits: torch.Tensor, maneuver: torch.Tensor,
               maneuver_probs: torch.Tensor) -> None:
        pred = self.maneuver_probs(traj, logits, self.threshold).to(torch.float64)       # (B, 3)
        label = torch.nn.functional.one_hot(maneuver.long(), len(MANEUVERS)).to(torch.float64)
        truth = maneuver_probs.to(torch.float64)
        known = torch.isfinite(truth).all(dim=1).to(torch.float64)
        truth = torch.nan_to_num(truth)
        for k in range(len(MANEUVERS)):
            idx = _bin(pred[:, k], self.bins)
            self.count[k].index_add_(0, idx, torch.ones_like(pred[:, k]))
            self.pred_sum[k].index_add_(0, idx, pred[:, k])
            self.label_sum[k].index_add_(0, idx, label[:, k])
            self.truth_count[k].index_add_(0, idx, known)
            self.truth_sum[k].index_add_(0, idx, truth[:, k] * known)
            self.abs_err_sum[k] += ((pred[:, k] - truth[:, k]).abs() * known).sum()

    def compute(self) -> dict:
        out = {}
        for k, name in enumerate(MANEUVERS):
            n, nt = self.count[k].sum(), self.truth_count[k].sum()
            d = {"count": [int(c) for c in self.count[k].tolist()],
                 "predicted": _ratio(self.pred_sum[k], self.count[k]),
                 "label_frequency": _ratio(self.label_sum[k], self.count[k]),
                 "mean_predicted": float(self.pred_sum[k].sum() / n) if n else None,
                 "label_share": float(self.label_sum[k].sum() / n) if n else None,
                 "ece_vs_labels": _ece(self.count[k], self.pred_sum[k], self.label_sum[k])}
            if nt > 0:
                d.update({"true_probability": _ratio(self.truth_sum[k], self.truth_count[k]),
                          "mean_true": float(self.truth_sum[k].sum() / nt),
                          "mae_vs_truth": float(self.abs_err_sum[k] / nt), "samples_with_truth": int(nt)})
            out[name] = d
        return {"bin_edges": torch.linspace(0, 1, self.bins + 1).tolist(), "turn_threshold_deg": self.threshold,
                "maneuvers": out}

    @staticmethod
    def summary(result: dict) -> dict[str, float]:
        """Mean over the three maneuvers of the ECE against the labels."""
        eces = [d["ece_vs_labels"] for d in result["maneuvers"].values() if d["ece_vs_labels"] is not None]
        return {"maneuver_ece": sum(eces) / len(eces)} if eces else {}
