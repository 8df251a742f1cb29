"""How noisy a source's tracks are at the 2-Hz keyframes, and how long its accelerations last.

A dataset annotated at 2 Hz and interpolated to 10 Hz (nuScenes via ScenarioNet) has positions that
are exact only at keyframes. Per vehicle track (moving on average faster than 3 m/s, observed without
gaps for ≥ 4 s), this takes the positions every ``every`` steps at the phase where the 10-Hz second
difference peaks (the keyframes; any phase for a tracker's 10-Hz track), the along-track
acceleration between consecutive 0.5-s segments, and reports per source:

- *std(a)*: the median over tracks of that acceleration's standard deviation (m/s²);
- *lag-1 / lag-2 autocorrelation*: of the same acceleration, mean over tracks. White annotation noise
  of σ on each keyframe gives a = (e₊ − 2e₀ + e₋) / 0.25 s², so lag-1 −4/6 = −0.67, lag-2 +1/6 = 0.17
  and std √96 σ ≈ 9.8 σ; a real acceleration that lasts gives positive lags;
- *interpolated keyframes*: the mean over tracks of the share of inner keyframes within 5 mm of the
  midpoint of their neighbours (an annotation tool's interpolation, not an annotated box);
- *speed = slope ahead / behind*: at the steps where the displacement speed jumps by > 0.3 m/s, how
  often the source's own speed (what ``state[0]`` and the CV baseline use) is the slope of the step
  ahead or of the step behind (within 0.05 m/s). "Ahead" means the state at t knows where the actor
  is at the next keyframe — the nuScenes prediction helper differences the current and previous
  annotations instead.

The built-in world is measured at several ``keyframe_noise_m`` values (all scenes keyframed, the
``experiment=real_transfer`` world otherwise), so its rows say which annotation noise a real source's
std(a) and lag-1 match, and its lag-2 whether its drivers' accelerations last longer than the real ones.

    python research/keyframe_noise.py [--data ../shared/data] [--noise 0.05 0.1 0.2 0.4] [--interpolated 0 0.35] \
        [--per-scene] [--out docs/results/keyframe_noise.md]
"""
import argparse
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import numpy as np  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from mtp.reporting.runs import publish_study  # noqa: E402


def keyframes(position: np.ndarray, every: int = 5) -> np.ndarray:
    """(K, 2) positions every ``every`` steps of one gap-free track ``position`` (T, 2), at the phase
    where the 10-Hz second difference peaks (the keyframes); empty when the track is too short."""
    if len(position) < 3 * every + 2:
        return np.zeros((0, 2))
    d2 = np.linalg.norm(position[2:] - 2 * position[1:-1] + position[:-2], axis=1)   # at steps 1 … T-2
    phase = 1 + int(np.argmax([d2[k::every].mean() for k in range(every)]))
    return position[phase::every]


def interpolated_share(keys: np.ndarray, tol_m: float = 0.005) -> float:
    """The share of inner keyframes ``keys`` (K, 2) within ``tol_m`` of the midpoint of their two
    neighbours: boxes the annotation tool interpolated rather than annotated (NaN below 3 keyframes)."""
    if len(keys) < 3:
        return float("nan")
    return float((np.linalg.norm(keys[1:-1] - (keys[:-2] + keys[2:]) / 2, axis=1) < tol_m).mean())


def speed_slopes(position: np.ndarray, speed: np.ndarray, dt: float = 0.1, jump: float = 0.3,
                 tol: float = 0.05) -> tuple[int, int, int]:
    """At the steps of one gap-free track ``position`` (T, 2) where the displacement speed changes by
    more than ``jump`` m/s, how often the source's ``speed`` (T,) there is the slope of the step ahead,
    of the step behind (within ``tol`` m/s): ``(steps, ahead, behind)``. A speed that equals the slope
    ahead knows where the actor will be at the next step (and, between keyframes, the next keyframe)."""
    back = np.linalg.norm(np.diff(position, axis=0), axis=1) / dt          # (T-1,) step s-1 -> s
    s = 1 + np.flatnonzero(np.abs(back[1:] - back[:-1]) > jump)            # steps where it changes
    ahead, behind = np.abs(speed[s] - back[s]) < tol, np.abs(speed[s] - back[s - 1]) < tol
    return len(s), int(ahead.sum()), int(behind.sum())


def keyframe_accelerations(position: np.ndarray, every: int = 5, dt: float = 0.1) -> np.ndarray:
    """(K,) along-track accelerations (m/s²) between consecutive segments of ``every`` steps of one
    gap-free track ``position`` (T, 2), taken at the phase where the second difference peaks."""
    return _accelerations(keyframes(position, every), every, dt)


def _accelerations(keys: np.ndarray, every: int = 5, dt: float = 0.1) -> np.ndarray:
    """(K-2,) along-track accelerations (m/s²) between the consecutive segments of keyframes ``keys`` (K, 2)."""
    if len(keys) < 3:
        return np.zeros(0)
    seg = np.diff(keys, axis=0) / (every * dt)                                      # segment velocities
    speed = np.linalg.norm(seg, axis=1)
    along = seg[1:] / np.maximum(speed[1:, None], 1e-9)
    return np.sum(np.diff(seg, axis=0) * along, axis=1) / (every * dt)


def autocorrelation(a: np.ndarray, lag: int) -> float:
    a = a - a.mean()
    den = float((a * a).sum())
    return float((a[:-lag] * a[lag:]).sum() / den) if len(a) > lag and den > 0 else float("nan")


def track_statistics(scenes, min_speed: float = 3.0, min_steps: int = 40) -> dict:
    """Median std(a), mean lag-1 and lag-2 autocorrelation and the mean share of interpolated
    keyframes over the vehicle tracks of ``scenes``."""
    stds, lag1, lag2, interp = [], [], [], []
    slopes = np.zeros(3, int)                    # steps where the speed jumps, its speed ahead / behind
    for scene in scenes:
        tr = scene.tracks
        for i in range(len(tr.ids)):
            if tr.object_type[i] not in ("vehicle", "bus"):
                continue
            idx = np.flatnonzero(tr.valid[i])
            if len(idx) < min_steps or not tr.valid[i, idx[0]:idx[-1] + 1].all():
                continue
            p = tr.position[i, idx[0]:idx[-1] + 1].astype(np.float64)
            if np.linalg.norm(p[-1] - p[0]) / ((len(p) - 1) * scene.dt) < min_speed:
                continue
            keys = keyframes(p)
            a = _accelerations(keys, dt=scene.dt)
            if len(a) < 4:
                continue
            stds.append(a.std())
            interp.append(interpolated_share(keys))
            if tr.velocity is not None:
                v = np.linalg.norm(tr.velocity[i, idx[0]:idx[-1] + 1].astype(np.float64), axis=-1)
                slopes += speed_slopes(p, v, scene.dt)
            lag1.append(autocorrelation(a, 1))
            lag2.append(autocorrelation(a, 2))
    if not stds:
        return {"tracks": 0}
    return {"tracks": len(stds), "std_a": float(np.median(stds)), "lag1": float(np.nanmean(lag1)),
            "lag2": float(np.nanmean(lag2)), "interpolated": float(np.nanmean(interp)),
            "speed_ahead": float(slopes[1] / slopes[0]) if slopes[0] else float("nan"),
            "speed_behind": float(slopes[2] / slopes[0]) if slopes[0] else float("nan")}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    p.add_argument("--noise", type=float, nargs="+", default=[0.05, 0.1, 0.2, 0.4])
    p.add_argument("--scenes", type=int, default=8, help="built-in world scenes per noise level")
    p.add_argument("--interpolated", type=float, nargs="+", default=None,
                   help="the world's keyframe_interpolated_fraction values to measure (default: the preset's)")
    p.add_argument("--per-scene", action="store_true", help="also a row per scene of each real source")
    p.add_argument("--out", default=None, help="a markdown file for the table")
    a = p.parse_args()
    from hydra.utils import instantiate

    from mtp.reporting.transfer import ROOT_OF, SOURCES

    rows = []
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for config, label in SOURCES.items():
            root = Path(a.data) / ROOT_OF[config]
            if not root.exists():
                continue
            cfg = compose("train", overrides=[f"data={config}", f"data.root={root}"])
            src = instantiate(cfg.data.source)
            rows.append((label, track_statistics(src.load(s) for s in src.scene_ids())))
            if a.per_scene:
                rows += [(f"{label}: {s}", track_statistics([src.load(s)])) for s in src.scene_ids()]
        world = compose("train", overrides=["experiment=real_transfer"]).data.source
    OmegaConf.set_struct(world, False)          # keyframe_interpolated_fraction may be absent from the preset
    fractions = a.interpolated if a.interpolated is not None else [
        float(world.tracker.get("keyframe_interpolated_fraction", 0.0))]
    for interpolated in fractions:
        for noise in a.noise:
            cfg = OmegaConf.merge(world, {"num_scenes": a.scenes, "tracker": {
                "keyframe_fraction": 1.0, "keyframe_noise_m": noise, "keyframe_interpolated_fraction": interpolated}})
            src = instantiate(cfg)
            rows.append((f"built-in world, every scene keyframed at {noise:g} m"
                         + (f", {interpolated:.0%} of keyframes interpolated" if interpolated else ""),
                         track_statistics(src.load(s) for s in src.scene_ids())))
    lines = ["| source | tracks | std(a) median (m/s²) | lag-1 autocorrelation | lag-2 autocorrelation | "
             "interpolated keyframes | speed = slope ahead / behind |", "|---|---:|---:|---:|---:|---:|---|"]
    fmt = {"std_a": "{:.2f}", "lag1": "{:+.2f}", "lag2": "{:+.2f}", "interpolated": "{:.0%}"}
    for label, s in rows:
        slope = ("–" if not s["tracks"] or np.isnan(s["speed_ahead"])
                 else f"{s['speed_ahead']:.0%} / {s['speed_behind']:.0%}")
        lines.append(f"| {label} | {s['tracks']} | " + (" | ".join(f.format(s[k]) for k, f in fmt.items())
                                                         if s["tracks"] else "– | – | – | –") + f" | {slope} |")
    publish_study("research/keyframe_noise.py", sys.argv[1:], "white keyframe noise alone gives lag-1 −0.67, "
                  "lag-2 +0.17.", lines, a.out)

if __name__ == "__main__":
    main()
