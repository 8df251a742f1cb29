"""The built-in synthetic world: a random town per scene, simulated traffic, a tracker.

Scene ``synth-000042`` is generated from ``(seed, 42)`` alone, so any subset of scenes can
be made in any order, in any process, with the same result.
"""
from __future__ import annotations

import numpy as np

from mtp.data.scene import VEHICLE, Scene, Tracks
from mtp.data.sources.base import SceneSource
from mtp.data.sources.town import build_town
from mtp.data.sources.traffic import TrafficConfig, simulate, track

TRACKER_CONVERGE_STEPS = 30  # tracked but not recorded: the filter's start-up transient


class SyntheticSource(SceneSource):
    """Source of ``num_scenes`` synthetic scenes.

    Args:
        num_scenes: how many scenes the dataset has.
        seed: dataset seed; scene i uses ``np.random.default_rng([seed, i])``.
        duration_s: recorded length of each scene.
        warmup_s: simulated before recording so traffic is in a steady state.
        grid: town size in intersections (nx, ny).
        traffic: :class:`TrafficConfig` fields.
        tracker: keyword arguments of :func:`mtp.data.sources.traffic.track`.
    """

    name = "synthetic"
    dt = 0.1

    def __init__(self, num_scenes: int = 60, seed: int = 0, duration_s: float = 16.0, warmup_s: float = 10.0,
                 grid=(4, 4), block_m=(70.0, 110.0), drop_street_prob: float = 0.15, crosswalk_prob: float = 0.7,
                 traffic: dict | None = None, tracker: dict | None = None):
        if num_scenes < 1:
            raise ValueError(f"data.source.num_scenes must be >= 1, got {num_scenes}")
        self.num_scenes, self.seed = int(num_scenes), int(seed)
        self.steps = int(round(duration_s / self.dt))
        self.warmup_steps = int(round(warmup_s / self.dt))
        self.town_kwargs = dict(grid=tuple(grid), block_m=tuple(block_m), drop_street_prob=drop_street_prob,
                                crosswalk_prob=crosswalk_prob)
        self.traffic = TrafficConfig(**{k: tuple(v) if isinstance(v, (list, tuple)) else v
                                        for k, v in dict(traffic or {}).items()})
        self.tracker = dict(tracker or {})

    def scene_ids(self) -> list[str]:
        return [f"synth-{i:06d}" for i in range(self.num_scenes)]

    def load(self, scene_id: str) -> Scene:
        index = int(scene_id.split("-")[1])
        rng = np.random.default_rng([self.seed, index])
        town = build_town(rng, **self.town_kwargs)
        lead = min(TRACKER_CONVERGE_STEPS, self.warmup_steps)
        poses, probs, junction, sizes = simulate(town, self.traffic, rng, self.steps + lead, self.warmup_steps - lead, self.dt)
        pos, vel, head = track(poses, rng, self.dt, **self.tracker)
        n = poses.shape[0]
        tracks = Tracks(
            ids=[str(i) for i in range(n)], object_type=[VEHICLE] * n,
            position=pos[:, lead:], heading=head[:, lead:], velocity=vel[:, lead:],
            valid=np.ones((n, self.steps), bool), size=sizes, category=np.full(n, 2))
        return Scene(id=scene_id, source=self.name, dt=self.dt, map=town.map, tracks=tracks,
                     maneuver_probs=probs[:, lead:], in_junction=junction[:, lead:], meta={"true_pose": poses[:, lead:]})
