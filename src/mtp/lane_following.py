"""Lane-following (LF) inference: one raster per candidate lane, one trajectory per raster, all
candidates of an actor in a single batched forward pass.

The model is an LF checkpoint (``experiment=lane_following``: M = 1, rasters with the followed lane
drawn). The result is multimodal with one mode per candidate lane; mode probabilities are the lane
scores of :mod:`mtp.lanes` (association quality, shared equally by the branches of a lane). An actor
with no candidate lane gets ``None``, so the caller can hand it to an MTP model (the paper processes
lane-following and other actors separately).
"""
from __future__ import annotations

import numpy as np
import torch

from mtp.lanes import LaneConfig, LaneGraph, candidate_paths
from mtp.raster import RasterConfig, SceneRasterizer
from mtp.samples import actor_state
from mtp.scene import Scene


class LaneFollowingPredictor:
    def __init__(self, model: torch.nn.Module, raster: RasterConfig, lanes: LaneConfig = LaneConfig(),
                 state_window: int = 5):
        if raster.followed_lane == "none":
            raise ValueError("lane-following inference needs rasters with raster.followed_lane=overlay|channel")
        self.model, self.raster, self.lanes, self.window = model.eval(), raster, lanes, state_window

    @torch.inference_mode()
    def predict(self, scene: Scene, track: int, t: int, rasterizer: SceneRasterizer | None = None,
                graph: LaneGraph | None = None) -> dict | None:
        """``traj`` (K, H, 2) actor frame at t (metres), ``probs`` (K,), ``candidates`` (the K
        :class:`mtp.lanes.Candidate`), ``rasters`` (K, C, S, S) uint8; None without candidates.
        For many actors of one scene, pass its ``rasterizer`` and ``graph`` (built once)."""
        tr = scene.tracks
        state, _ = actor_state(scene, np.array([track]), t, self.window)
        cands = candidate_paths(graph or LaneGraph(scene.map), tr.position[track, t], float(tr.heading[track, t]), float(state[0, 0]),
                                self.lanes)
        if not cands:
            return None
        rasterizer = rasterizer or SceneRasterizer(scene, self.raster)
        rasters = torch.from_numpy(np.stack([rasterizer.render(track, t, lane_path=c.path).transpose(2, 0, 1).copy()
                                             for c in cands]))
        states = torch.as_tensor(state, dtype=torch.float32).expand(len(cands), -1)
        pred = self.model(rasters, states)
        return {"traj": pred["traj"][:, 0], "probs": torch.tensor([c.probability for c in cands]),
                "candidates": cands, "rasters": rasters}
