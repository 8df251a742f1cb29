"""How far a source's heading lies off its actors' direction of motion: the scale of ``model.rotate_deg``.

A raster is drawn in the actor's frame, +x along its recorded heading at t. Where the heading is a box's
orientation (an annotator's, a detector's) and not the direction the actor moves, the frame turns with its error;
``model.rotate_deg`` trains on worlds rotated about the actor by up to that much. Per source, over the vehicles'
steps at more than ``--min-speed`` m/s between two consecutive valid steps: the heading at the step minus the
direction of the displacement to the next (wrapped, degrees) — its root mean square, median |offset| and 95th
percentile of |offset| — and, for scale, the heading's own jitter (the heading minus its centred 9-step mean, std).

    python research/heading_offset.py [--data ../shared/data] [--interaction <dir with maps/ and
        recorded_trackfiles/>] [--scenes 40] [--out docs/results/heading_offset.md]

``research/domain_gap.py`` gives the median offset at each sample's t, from the shards; this gives the spread, per
step, per place. ``--interaction``: INTERACTION's training locations, each on its own row (every ``k``-th scene
so that at most ``--scenes`` of a location are read); the held-out locations are not read.
"""
import argparse
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import numpy as np  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

from mtp.reporting.runs import publish_study  # noqa: E402


def heading_offsets(scenes, min_speed: float = 3.0, window: int = 9) -> tuple[np.ndarray, np.ndarray]:
    """Degrees: the heading minus the direction of motion at every vehicle step above ``min_speed`` (m/s)
    between two consecutive valid steps, and the heading minus its centred ``window``-step mean there."""
    off, jitter = [], []
    for scene in scenes:
        tr = scene.tracks
        for i in range(len(tr.ids)):
            if tr.object_type[i] not in ("vehicle", "bus"):
                continue
            v = tr.valid[i]
            idx = np.flatnonzero(v[:-1] & v[1:])
            if not len(idx):
                continue
            d = tr.position[i, idx + 1] - tr.position[i, idx]
            fast = np.linalg.norm(d, axis=1) / scene.dt > min_speed
            h = tr.heading[i, idx]
            o = (h - np.arctan2(d[:, 1], d[:, 0]) + np.pi) % (2 * np.pi) - np.pi
            off.append(o[fast])
            full = np.flatnonzero(v)
            if len(full) >= window and (np.diff(full) == 1).all():
                hh = np.unwrap(tr.heading[i, full])
                mean = np.convolve(hh, np.ones(window) / window, mode="valid")
                step_fast = np.zeros(len(full), bool)
                step_fast[:-1] = np.linalg.norm(np.diff(tr.position[i, full], axis=0), axis=1) / scene.dt > min_speed
                half = window // 2
                jitter.append((hh[half:len(hh) - half] - mean)[step_fast[half:len(hh) - half]])
    cat = (lambda xs: np.degrees(np.concatenate(xs)) if xs else np.zeros(0))
    return cat(off), cat(jitter)


def _row(label: str, off: np.ndarray, jitter: np.ndarray) -> str:
    if not len(off):
        return f"| {label} | 0 | – | – | – | – |"
    a = np.abs(off)
    jit = f"{jitter.std():.2f}" if len(jitter) else "–"
    rms = np.sqrt(np.mean(off ** 2))
    return f"| {label} | {len(off):,} | {rms:.2f} | {np.median(a):.2f} | {np.percentile(a, 95):.2f} | {jit} |"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    p.add_argument("--interaction", default=None, help="INTERACTION's full recordings: its training locations")
    p.add_argument("--scenes", type=int, default=40, help="at most this many INTERACTION scenes a location")
    p.add_argument("--min-speed", type=float, default=3.0)
    p.add_argument("--out", default=None, help="a markdown file for the table")
    a = p.parse_args()
    from hydra.utils import instantiate

    from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, LOCATION_OF_SCENE
    from mtp.reporting.transfer import ROOT_OF, SOURCES

    lines = ["| source | steps | rms (deg) | median abs (deg) | 95th pct abs (deg) | heading jitter, std (deg) |",
             "|---|---:|---:|---:|---:|---:|"]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        if a.interaction:
            src = instantiate(compose("train", overrides=["data=interaction", f"data.root={a.interaction}"])
                              .data.source)
            by_location: dict[str, list[str]] = {}
            for sid in src.scene_ids():
                by_location.setdefault(re.match(LOCATION_OF_SCENE, sid).group(1), []).append(sid)
            for loc in sorted(set(by_location) - set(HELD_OUT_LOCATIONS)):
                ids = by_location[loc]
                ids = ids[::max(1, len(ids) // a.scenes)][:a.scenes]
                lines.append(_row(f"INTERACTION {loc} ({len(ids)} scenes)",
                                  *heading_offsets((src.load(s) for s in ids), a.min_speed)))
        for config, label in SOURCES.items():
            root = Path(a.data) / ROOT_OF[config]
            if not root.exists():
                continue
            src = instantiate(compose("train", overrides=[f"data={config}", f"data.root={root}"]).data.source)
            lines.append(_row(label, *heading_offsets((src.load(s) for s in src.scene_ids()), a.min_speed)))
    publish_study("research/heading_offset.py", sys.argv[1:], f"vehicles' steps above {a.min_speed:g} m/s: the "
                  "heading minus the direction of the next step's displacement.", lines, a.out, hide=a.interaction)

if __name__ == "__main__":
    main()
