"""The built-in synthetic world: a random town per scene, simulated traffic, a tracker.

Scene ``synth-000042`` is generated from ``(seed, 42)`` alone, so any subset of scenes can
be made in any order, in any process, with the same result.
"""
from __future__ import annotations

import numpy as np

from mtp.data.scene import VEHICLE, Scene, Tracks
from mtp.data.sources.base import SceneSource
from mtp.data.sources.town import build_town
from mtp.data.sources.traffic import TrafficConfig, annotate_keyframes, simulate, track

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
        tracker: keyword arguments of :func:`mtp.data.sources.traffic.track`, and three of its own:
            ``keyframe_fraction`` (default 0): the share of scenes observed instead as a dataset
            annotated at keyframes reports them (:func:`~mtp.data.sources.traffic.annotate_keyframes`:
            nuScenes' 2-Hz boxes interpolated to 10 Hz), drawn per scene; ``keyframe_every`` (5
            steps); ``keyframe_noise_m``: the annotation noise, one value or a ``[low, high]`` range
            drawn log-uniformly per scene (default [0.02, 0.2] m).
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
        self.keyframe_fraction = float(self.tracker.pop("keyframe_fraction", 0.0))
        self.keyframe_every = int(self.tracker.pop("keyframe_every", 5))
        noise = self.tracker.pop("keyframe_noise_m", (0.02, 0.2))
        try:
            noise = (float(noise),) * 2 if isinstance(noise, (int, float)) else tuple(float(x) for x in noise)
        except (TypeError, ValueError):
            raise ValueError(f"data.source.tracker.keyframe_noise_m must be a value or [low, high] in metres, got {noise}") from None
        if not 0.0 <= self.keyframe_fraction <= 1.0:
            raise ValueError(f"data.source.tracker.keyframe_fraction must be in [0, 1], got {self.keyframe_fraction}")
        if len(noise) != 2 or not 0.0 < noise[0] <= noise[1] or self.keyframe_every < 1:
            raise ValueError("data.source.tracker: keyframe_noise_m must be a value or [low, high] with 0 < low <= high "
                             f"and keyframe_every >= 1, got {list(noise)} and {self.keyframe_every}")
        self.keyframe_noise = noise

    def scene_ids(self) -> list[str]:
        return [f"synth-{i:06d}" for i in range(self.num_scenes)]

    def load(self, scene_id: str) -> Scene:
        index = int(scene_id.split("-")[1])
        rng = np.random.default_rng([self.seed, index])
        town = build_town(rng, **self.town_kwargs)
        lead = min(TRACKER_CONVERGE_STEPS, self.warmup_steps)
        poses, probs, junction, sizes = simulate(town, self.traffic, rng, self.steps + lead, self.warmup_steps - lead, self.dt)
        # Drawn only when on, so a world without keyframe scenes stays what it was.
        if self.keyframe_fraction > 0 and rng.random() < self.keyframe_fraction:
            lo, hi = np.log(self.keyframe_noise)
            pos, vel, head = annotate_keyframes(poses, rng, self.dt, self.keyframe_every, float(np.exp(rng.uniform(lo, hi))))
        else:
            pos, vel, head = track(poses, rng, self.dt, **self.tracker)
        n = poses.shape[0]
        tracks = Tracks(
            ids=[str(i) for i in range(n)], object_type=[VEHICLE] * n,
            position=pos[:, lead:], heading=head[:, lead:], velocity=vel[:, lead:],
            valid=np.ones((n, self.steps), bool), size=sizes, category=np.full(n, 2))
        return Scene(id=scene_id, source=self.name, dt=self.dt, map=town.map, tracks=tracks,
                     maneuver_probs=probs[:, lead:], in_junction=junction[:, lead:], meta={"true_pose": poses[:, lead:]})
