"""Lane-following (LF) inference: one raster per candidate lane, one trajectory per raster, all
candidates of an actor in a single batched forward pass.

The model is an LF checkpoint (``experiment=lane_following``: M = 1, rasters with the followed lane
drawn). The result is multimodal with one mode per candidate lane; mode probabilities are the lane
scores of :mod:`mtp.data.lanes` (association quality, shared equally by the branches of a lane). An actor
with no candidate lane gets no LF prediction and is handed to a fallback model (an MTP checkpoint or
a kinematic baseline), as the paper suggests processing lane-following and other actors separately.

- :class:`LaneFollowingPredictor`: one actor of a loaded scene (figures, applications).
- :class:`mtp.data.candidates.CandidateRasters` + :class:`LaneFollowingModel`: the evaluation path.
  The dataset adds every sample's candidate rasters to the batch of a plain (no lane drawn) test
  split; the model returns the usual ``traj`` / ``logits``, so :mod:`mtp.evaluation` scores LF like
  any model.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from mtp.data.candidates import CandidateRasters, candidate_rasters, check_lane_raster
from mtp.data.lanes import LaneConfig, LaneGraph
from mtp.data.raster import RasterConfig, SceneRasterizer
from mtp.data.samples import actor_state
from mtp.data.scene import Scene


class LaneFollowingPredictor:
    def __init__(self, model: torch.nn.Module, raster: RasterConfig, lanes: LaneConfig = LaneConfig(),
                 state_window: int = 5):
        check_lane_raster(raster)
        if getattr(model, "extra_inputs", ()):
            raise ValueError(f"lane following: the model takes {', '.join(model.extra_inputs)} (model.inputs); "
                             f"only raster and state models are supported here")
        self.model, self.raster, self.lanes, self.window = model.eval(), raster, lanes, state_window

    @torch.inference_mode()
    def predict(self, scene: Scene, track: int, t: int, rasterizer: SceneRasterizer | None = None,
                graph: LaneGraph | None = None) -> dict | None:
        """``traj`` (K, H, 2) actor frame at t (metres), ``probs`` (K,), ``candidates`` (the K
        :class:`mtp.data.lanes.Candidate`), ``rasters`` (K, C, S, S) uint8; None without candidates.
        For many actors of one scene, pass its ``rasterizer`` and ``graph`` (built once)."""
        state, _ = actor_state(scene, np.array([track]), t, self.window)
        cands, rasters = candidate_rasters(rasterizer or SceneRasterizer(scene, self.raster),
                                           graph or LaneGraph(scene.map), track, t, float(state[0, 0]), self.lanes)
        if not cands:
            return None
        rasters = torch.from_numpy(rasters)
        states = torch.as_tensor(state, dtype=torch.float32).expand(len(cands), -1)
        pred = self.model(rasters, states)
        return {"traj": pred["traj"][:, 0], "probs": torch.tensor([c.probability for c in cands]),
                "candidates": cands, "rasters": rasters}


class LaneFollowingModel(nn.Module):
    """LF model + fallback as one predictor for :mod:`mtp.evaluation`.

    ``forward(raster (B, C, S, S), state (B, 3), lane_rasters (B, K, C', S, S), lane_logits (B, K))``
    -> ``traj`` (B, M, H, 2) actor frame at t, ``logits`` (B, M) and ``mode_valid`` (B, M), with
    M = max(K, fallback modes). A sample with candidates gets one mode per candidate (the LF model
    on all candidate rasters of the batch in one pass) and the lane log probabilities as logits; one
    without gets the fallback's modes on its plain raster. Unused modes have logit −inf (probability
    0) and a copy of the sample's most probable trajectory, so no metric can prefer them.
    ``counts`` tallies samples with and without candidates.
    """

    extra_inputs = ("lane_rasters", "lane_logits")

    def __init__(self, lane_model: nn.Module, fallback: nn.Module, raster: RasterConfig, lanes: LaneConfig,
                 fallback_label: str = "fallback"):
        super().__init__()
        check_lane_raster(raster)
        for name, m in (("the lane model", lane_model), ("the fallback", fallback)):
            if getattr(m, "extra_inputs", ()):
                raise ValueError(f"lane following: {name} takes {', '.join(m.extra_inputs)} (model.inputs); "
                                 f"only raster and state models are supported here")
        self.lane_model, self.fallback, self.raster, self.lanes = lane_model, fallback, raster, lanes
        self.fallback_label = fallback_label
        self.modes = max(lanes.max_candidates, int(fallback.modes))
        self.counts = {"with_candidates": 0, "without_candidates": 0, "candidates": 0}

    def evaluation_notes(self) -> dict:
        """For ``metrics.json``: how many samples had candidates and who predicted the others."""
        return {"lane_following": {**self.counts, "fallback": self.fallback_label}}

    def dataset(self, base, source) -> CandidateRasters:
        """``base`` (a plain split) with the candidate rasters this model takes."""
        return CandidateRasters(base, source, self.raster, self.lanes)

    def forward(self, raster, state, lane_rasters, lane_logits) -> dict[str, torch.Tensor]:
        B, K = lane_logits.shape
        has = torch.isfinite(lane_logits)                                    # (B, K)
        off_lane = ~has.any(dim=1)
        lane = fb = None
        if has.any():
            flat_state = state[:, None].expand(B, K, state.shape[-1])[has]
            lane = self.lane_model(lane_rasters[has], flat_state)["traj"][:, 0].float()   # (N, H, 2)
        if off_lane.any():
            fb = self.fallback(raster[off_lane], state[off_lane])
        H = (lane if lane is not None else fb["traj"]).shape[-2]
        traj = state.new_zeros(B, self.modes, H, 2, dtype=torch.float32)
        logits = torch.full((B, self.modes), float("-inf"), device=state.device)
        if lane is not None:
            traj[:, :K][has] = lane
            logits[:, :K][has] = lane_logits[has].float()
        if fb is not None:
            m = fb["logits"].shape[1]
            traj[off_lane, :m] = fb["traj"].float()
            logits[off_lane, :m] = fb["logits"].float()
        valid = torch.isfinite(logits)
        best = traj[torch.arange(B, device=traj.device), logits.argmax(dim=1)]          # (B, H, 2)
        traj = torch.where(valid[..., None, None], traj, best[:, None])
        self.counts["with_candidates"] += int((~off_lane).sum())
        self.counts["without_candidates"] += int(off_lane.sum())
        self.counts["candidates"] += int(has.sum())
        return {"traj": traj, "logits": logits, "mode_valid": valid}
