"""Training augmentation that keeps the physics: a sample mirrored about its actor's heading.

Mirroring the actor frame (x forward, y left) as ``y -> -y`` turns a sample into the one of a world seen in a
mirror along the actor's heading: a left turn becomes a right turn, right-hand traffic left-hand traffic. What a
batch holds changes with it:

- ``raster`` (B, C, S, S) uint8: columns mirrored about the actor's column ``u0`` (``u = u0 - y / resolution``,
  :class:`mtp.data.raster.RenderContext`), so pixel column ``c`` goes to ``2 u0 - c``; the columns that fall off
  the image come back empty. Lane colours encode the lane's direction relative to the actor's heading
  (:func:`mtp.data.raster.lane_palette`, bin ``b`` of ``LANE_HUE_BINS``); mirrored, a relative direction ``d``
  becomes ``-d``, bin ``b`` becomes ``LANE_HUE_BINS - 1 - b``, so every lane pixel takes its mirrored bin's colour.
  Other channels (a followed-lane 4th channel) are only mirrored.
- ``state`` (B, 3): speed and acceleration stay, the heading-change rate (rad/s) changes sign.
- ``future``, ``history`` (B, H, 2) metres, actor frame: ``y`` changes sign; ``future_heading`` (B, H) rad too.
- ``maneuver`` (0 left, 1 straight, 2 right: :data:`mtp.data.scene.MANEUVER_NAMES`), ``maneuver_probs`` (B, 3):
  left and right swap; ``heading_change`` changes sign.

A rendered raster of the mirrored world equals the mirrored raster up to the pixel rounding of the drawing
(``tests/test_augment.py`` renders both). Mirroring is its own inverse.
"""
from __future__ import annotations

import torch

from mtp.data.raster import lane_palette
from mtp.data.scene import LEFT, RIGHT

_SIGNED_Y = ("future", "history")


def _palette_codes() -> tuple[torch.Tensor, torch.Tensor]:
    """Sorted 24-bit codes of the lane colours and, for each, the RGB of its mirrored bin (B, 3) uint8."""
    pal = torch.as_tensor(lane_palette(), dtype=torch.int64)                       # (bins, 3)
    codes = pal[:, 0] << 16 | pal[:, 1] << 8 | pal[:, 2]
    order = torch.argsort(codes)
    mirrored = pal.flip(0)                                                         # bin b -> bins - 1 - b
    return codes[order], mirrored[order].to(torch.uint8)


_CODES, _MIRRORED = _palette_codes()
_LANE_MAX = int(lane_palette().max(axis=1).min())      # the same for every bin (HSV value)
assert (lane_palette().max(axis=1) == _LANE_MAX).all()


def mirror_rasters(raster: torch.Tensor, u0: int) -> torch.Tensor:
    """(B, C, S, S) uint8 rasters mirrored about pixel column ``u0``, lane colours to their mirrored bins."""
    if raster.dtype != torch.uint8:
        raise TypeError(f"mirror_rasters: expected uint8 rasters, got {raster.dtype}")
    S = raster.shape[-1]
    out = torch.zeros_like(raster)
    # column c -> 2 u0 - c: the source columns [lo, hi] that land inside [0, S), reversed
    lo, hi = max(0, 2 * u0 - (S - 1)), min(S - 1, 2 * u0)
    out[..., 2 * u0 - hi:2 * u0 - lo + 1] = raster[..., lo:hi + 1].flip(-1)
    # Every lane colour has the palette's value as its largest channel: only those pixels are looked up.
    pix = out[:, :3].permute(0, 2, 3, 1)                                           # (B, S, S, 3), a view
    cand = pix.amax(-1) == _LANE_MAX
    if cand.any():
        rgb = pix[cand].to(torch.int64)                                            # (N, 3)
        code = rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2]
        codes, mirrored = _CODES.to(raster.device), _MIRRORED.to(raster.device)
        at = torch.searchsorted(codes, code).clamp_(max=len(codes) - 1)
        lane = codes[at] == code
        new = rgb.to(torch.uint8)
        new[lane] = mirrored[at[lane]]
        pix[cand] = new                                                            # writes into out
    return out


def mirror_batch(batch: dict, p: float, u0: int, generator: torch.Generator | None = None) -> dict:
    """``batch`` with a share ``p`` of its samples (drawn with ``generator``) mirrored; the others untouched."""
    n = len(batch["state"])
    pick = (torch.rand(n, generator=generator) < p).to(batch["state"].device)
    if not pick.any():
        return batch
    out = dict(batch)
    idx = pick.nonzero(as_tuple=True)[0]
    raster = batch["raster"].clone()
    raster[idx] = mirror_rasters(batch["raster"][idx], u0)
    out["raster"] = raster
    state = batch["state"].clone()
    state[idx, 2] = -state[idx, 2]
    out["state"] = state
    for key in _SIGNED_Y:
        if key in batch:
            v = batch[key].clone()
            v[idx, ..., 1] = -v[idx, ..., 1]
            out[key] = v
    for key in ("future_heading", "heading_change"):
        if key in batch:
            v = batch[key].clone()
            v[idx] = -v[idx]
            out[key] = v
    left, right = LEFT, RIGHT
    if "maneuver" in batch:
        m = batch["maneuver"].clone()
        was = m[idx]
        m[idx] = torch.where(was == left, right, torch.where(was == right, left, was)).to(m.dtype)
        out["maneuver"] = m
    if "maneuver_probs" in batch:
        q = batch["maneuver_probs"].clone()
        q[idx, left], q[idx, right] = batch["maneuver_probs"][idx, right], batch["maneuver_probs"][idx, left]
        out["maneuver_probs"] = q
    return out

