"""Splits by a stable hash of the scene id (or any id: an INTERACTION recording), shared by
precompute and the sources that assign their own splits."""
from __future__ import annotations

import hashlib
import logging

import numpy as np

log = logging.getLogger(__name__)
SPLITS = ("train", "val", "test")


def _unit_hash(seed: int, scene_id: str) -> float:
    """A number in [0, 1) that depends on (seed, scene id) alone."""
    digest = hashlib.sha256(f"{seed}/{scene_id}".encode()).digest()
    return int.from_bytes(digest[:8], "big") / 2 ** 64


def assign_splits(scene_ids: list[str], ratios=(3, 1, 1), seed: int = 0,
                  official: dict[str, str | None] | None = None) -> dict[str, str]:
    """scene id -> split. ``official`` (id -> split or None) wins where it names one. Every other
    scene goes by a stable hash of ``(seed, id)``: h in [0, 1) falls in train below 3/5, in val
    below 4/5, else in test (for ratios 3:1:1), so a scene's split never depends on which other
    scenes exist — a missing scene moves no other — and the shares approach the ratios (on 60
    scenes they are within a few scenes of them).

    Small sets: where the hash leaves a split of positive ratio empty and at least 3 scenes are
    split by hash, the scene whose hash lies nearest that split's interval moves there from the
    split with the most scenes (repeated until none is empty). The first 7 synthetic scenes all hash
    to train, for one; with this rule 3 to 7 scenes still give a val and a test scene. Only such
    small sets are touched (on 60 scenes no split is empty)."""
    r = np.asarray(ratios, float)
    if r.shape != (3,) or (r < 0).any() or r.sum() <= 0:
        raise ValueError(f"data.split.ratios must be three non-negative numbers, got {list(ratios)}")
    bounds = np.cumsum(r / r.sum())
    lower = np.concatenate([[0.0], bounds[:-1]])
    out, hashed = {}, {}
    for sid in sorted(scene_ids):
        split = (official or {}).get(sid)
        if split is not None:
            if split not in SPLITS:
                raise ValueError(f"scene {sid}: official split '{split}' is not one of {SPLITS}")
            out[sid] = split
        else:
            hashed[sid] = _unit_hash(seed, sid)
            out[sid] = SPLITS[min(int(np.searchsorted(bounds, hashed[sid], side="right")), 2)]
    if len(hashed) >= 3:
        for k, split in enumerate(SPLITS):
            if r[k] == 0 or any(s == split for s in out.values()):
                continue
            counts = {s: sum(out[x] == s for x in hashed) for s in SPLITS}
            donor = max(SPLITS, key=lambda s: (counts[s], -SPLITS.index(s)))
            if counts[donor] < 2:
                continue
            # the donor's scene nearest the empty split's interval [lower, upper)
            dist = {x: max(lower[k] - h, h - bounds[k], 0.0) for x, h in hashed.items() if out[x] == donor}
            moved = min(dist, key=lambda x: (dist[x], x))
            out[moved] = split
            log.info("split: %s moved from %s to the empty %s split (%d scenes split by hash; docs/DATA.md)", moved,
                     donor, split, len(hashed))
    return out
