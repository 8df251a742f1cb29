"""Lane-following (LF) inference: one raster per candidate lane, one trajectory per raster, all
candidates of an actor in a single batched forward pass.

The model is an LF checkpoint (``experiment=lane_following``: M = 1, rasters with the followed lane
drawn). The result is multimodal with one mode per candidate lane; mode probabilities are the lane
scores of :mod:`mtp.lanes` (association quality, shared equally by the branches of a lane). An actor
with no candidate lane gets no LF prediction and is handed to a fallback model (an MTP checkpoint or
a kinematic baseline), as the paper suggests processing lane-following and other actors separately.

- :class:`LaneFollowingPredictor`: one actor of a loaded scene (figures, applications).
- :class:`CandidateRasters` + :class:`LaneFollowingModel`: the evaluation path. The dataset adds
  every sample's candidate rasters to the batch of a plain (no lane drawn) test split; the model
  returns the usual ``traj`` / ``logits``, so :mod:`mtp.evaluation` scores LF like any model.
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import torch
from torch import nn

from mtp.lanes import Candidate, LaneConfig, LaneGraph, candidate_paths
from mtp.raster import RasterConfig, SceneRasterizer
from mtp.samples import actor_state
from mtp.scene import Scene


def candidate_rasters(rasterizer: SceneRasterizer, graph: LaneGraph, track: int, t: int, speed: float,
                      cfg: LaneConfig) -> tuple[list[Candidate], np.ndarray]:
    """An actor's candidate lanes and (K, C, S, S) uint8 rasters, one per candidate with its path drawn."""
    tr = rasterizer.scene.tracks
    cands = candidate_paths(graph, tr.position[track, t], float(tr.heading[track, t]), speed, cfg)
    C, S = rasterizer.cfg.channels, rasterizer.cfg.size
    rasters = np.zeros((len(cands), C, S, S), np.uint8)
    buf = np.zeros((S, S, C), np.uint8)   # one drawing buffer for all candidates
    for k, c in enumerate(cands):
        rasters[k] = rasterizer.render(track, t, buf, lane_path=c.path).transpose(2, 0, 1)
    return cands, rasters


def _check_lane_raster(raster: RasterConfig) -> None:
    if raster.followed_lane == "none":
        raise ValueError("lane-following inference needs rasters with raster.followed_lane=overlay|channel")


class LaneFollowingPredictor:
    def __init__(self, model: torch.nn.Module, raster: RasterConfig, lanes: LaneConfig = LaneConfig(),
                 state_window: int = 5):
        _check_lane_raster(raster)
        self.model, self.raster, self.lanes, self.window = model.eval(), raster, lanes, state_window

    @torch.inference_mode()
    def predict(self, scene: Scene, track: int, t: int, rasterizer: SceneRasterizer | None = None,
                graph: LaneGraph | None = None) -> dict | None:
        """``traj`` (K, H, 2) actor frame at t (metres), ``probs`` (K,), ``candidates`` (the K
        :class:`mtp.lanes.Candidate`), ``rasters`` (K, C, S, S) uint8; None without candidates.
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


class CandidateRasters(torch.utils.data.Dataset):
    """A split of plain shards (:class:`mtp.datamodule.ShardDataset`) with each sample's candidate
    lanes added, rendered on the fly from its scene (loaded from ``source``, a few scenes cached
    per loader worker; samples come scene by scene, so each scene is loaded about once).

    Adds to a batch: ``lane_rasters`` uint8 (B, K, C, S, S), zero where a sample has fewer than
    K = ``lanes.max_candidates`` candidates, and ``lane_logits`` float32 (B, K), the log lane
    probabilities, −inf where there is no candidate.
    """

    def __init__(self, base, source, raster: RasterConfig, lanes: LaneConfig, cache_scenes: int = 4):
        _check_lane_raster(raster)
        self.base, self.source, self.raster, self.lanes = base, source, raster, lanes
        self.sizes = base.sizes   # the sampler's shard-local order is the base's
        self.cache_scenes = cache_scenes
        self._scenes: OrderedDict = OrderedDict()

    def __len__(self) -> int:
        return len(self.base)

    def _scene(self, scene_id: str):
        if scene_id not in self._scenes:
            scene = self.source.load(scene_id)
            self._scenes[scene_id] = (SceneRasterizer(scene, self.raster), LaneGraph(scene.map))
            while len(self._scenes) > self.cache_scenes:
                self._scenes.popitem(last=False)
        self._scenes.move_to_end(scene_id)
        return self._scenes[scene_id]

    def __getitems__(self, indices) -> dict:
        batch = self.base.__getitems__(indices)
        B, K, S, C = len(indices), self.lanes.max_candidates, self.raster.size, self.raster.channels
        rasters = np.zeros((B, K, C, S, S), np.uint8)
        logits = np.full((B, K), -np.inf, np.float32)
        for b in range(B):
            rasterizer, graph = self._scene(batch["scene_id"][b])
            cands, r = candidate_rasters(rasterizer, graph, int(batch["track_index"][b]), int(batch["t"][b]),
                                         float(batch["state"][b, 0]), self.lanes)
            rasters[b, :len(cands)] = r
            logits[b, :len(cands)] = np.log([c.probability for c in cands])
        batch["lane_rasters"], batch["lane_logits"] = torch.from_numpy(rasters), torch.from_numpy(logits)
        return batch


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

    def __init__(self, lane_model: nn.Module, fallback: nn.Module, raster: RasterConfig, lanes: LaneConfig):
        super().__init__()
        _check_lane_raster(raster)
        self.lane_model, self.fallback, self.raster, self.lanes = lane_model, fallback, raster, lanes
        fallback_modes = fallback.modes if hasattr(fallback, "modes") else fallback.hparams.modes
        self.modes = max(lanes.max_candidates, int(fallback_modes))
        self.loss = getattr(lane_model, "loss", None)   # its distance scores mode calibration
        self.counts = {"with_candidates": 0, "without_candidates": 0, "candidates": 0}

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
