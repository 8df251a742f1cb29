"""Candidate-lane rasters for lane-following (LF) models: for an actor, one raster per candidate lane
(:func:`mtp.data.lanes.candidate_paths`) with that lane drawn (``raster.followed_lane``).

- :func:`candidate_rasters`: one actor of a scene -> its candidates and (K, C, S, S) uint8 rasters.
- :class:`CandidateRasters`: a split of plain shards with every sample's candidate rasters added to
  its batch, rendered on the fly in the loader workers (the LF evaluation path).
"""
from __future__ import annotations

from collections import OrderedDict

import numpy as np
import torch

from mtp.data.lanes import Candidate, LaneConfig, LaneGraph, candidate_paths
from mtp.data.raster import RasterConfig, SceneRasterizer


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


def padded_candidates(rasterizer: SceneRasterizer, graph: LaneGraph, track: int, t: int, speed: float,
                      cfg: LaneConfig) -> tuple[np.ndarray, np.ndarray]:
    """(K, C, S, S) uint8 candidate rasters, zero past the actor's candidates, and (K,) float32 log
    lane probabilities, −inf where there is no candidate; K = ``cfg.max_candidates``."""
    cands, r = candidate_rasters(rasterizer, graph, track, t, speed, cfg)
    K, C, S = cfg.max_candidates, rasterizer.cfg.channels, rasterizer.cfg.size
    rasters = np.zeros((K, C, S, S), np.uint8)
    logits = np.full(K, -np.inf, np.float32)
    rasters[:len(cands)] = r[:K]
    logits[:len(cands)] = np.log([c.probability for c in cands][:K])
    return rasters, logits


def check_lane_raster(raster: RasterConfig) -> None:
    if raster.followed_lane == "none":
        raise ValueError("lane-following inference needs rasters with raster.followed_lane=overlay|channel")


class CandidateRasters(torch.utils.data.Dataset):
    """A split of plain shards (:class:`mtp.data.datamodule.ShardDataset`) with each sample's candidate
    lanes added, rendered on the fly from its scene (loaded from ``source``, a few scenes cached
    per loader worker; samples come scene by scene, so each scene is loaded about once).

    Adds to a batch: ``lane_rasters`` uint8 (B, K, C, S, S), zero where a sample has fewer than
    K = ``lanes.max_candidates`` candidates, and ``lane_logits`` float32 (B, K), the log lane
    probabilities, −inf where there is no candidate.
    """

    def __init__(self, base, source, raster: RasterConfig, lanes: LaneConfig, cache_scenes: int = 4):
        check_lane_raster(raster)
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
        rasters, logits = zip(*(padded_candidates(*self._scene(batch["scene_id"][b]), int(batch["track_index"][b]),
                                                  int(batch["t"][b]), float(batch["state"][b, 0]), self.lanes)
                                for b in range(len(indices))))
        batch["lane_rasters"] = torch.from_numpy(np.stack(rasters))
        batch["lane_logits"] = torch.from_numpy(np.stack(logits))
        return batch
