"""Training augmentation that keeps the physics: a sample mirrored about its actor's heading, or its world
rotated about the actor by a small angle; and layer dropout, a raster drawn without one of its layers.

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

Rotating the world about the actor by ``a`` (rad, counter-clockwise: +x towards +y) is what a heading estimate off
by ``-a`` gives: the sample as it would be if the frame's +x lay ``a`` to the right of where it does. Real tracks'
headings stand a few degrees off their direction of motion (docs/results/heading_offset.md). With it:

- ``raster``: every pixel offset ``(du, dv)`` from the actor's pixel ``(u0, v0)`` takes the pixel at
  ``R(a) (du, dv)`` (``u = u0 - y / resolution``, ``v = v0 - x / resolution``: a world rotated by ``a`` in the actor
  frame is the image rotated by ``-a``), nearest pixel, empty where it comes from outside. A lane's direction
  relative to the heading gains ``a``: every lane colour moves ``round(a / bin width)`` bins round the palette (the
  bins are 10 degrees: within ±5 degrees none moves; the colour is off by at most half a bin, as drawn).
- ``future``, ``history``: ``(x, y) -> R(a) (x, y)``; ``future_heading`` gains ``a``. The state (speed,
  acceleration, heading rate), the maneuver and the heading change stay.

Layer dropout draws a sample's raster as if a map or actor layer were left out (``raster.drop_layers``, one
layer at a time, per sample), from the drawn raster: every layer has colours of its own
(:mod:`mtp.data.raster`), so its pixels are found by colour and take what the raster without it holds there —
exactly for ``drivable`` (its pixels empty) and ``lane_direction`` (every lane in the colour of a lane along the
heading); for the layers drawn over the road (``crosswalks``, ``lanes``, ``actors`` — the other actors —,
``history`` — every box but the newest —, ``target``) the road's colour, which is what lies under them wherever
they lie on the drivable area (off it the rendered raster is empty there). Only the raster changes. Antialiased
rasters (``raster.antialias``) blend colours at edges: those pixels stay as drawn.
"""
from __future__ import annotations

import torch

from mtp.data.raster import ACTOR_RGB, CROSSWALK_RGB, DRIVABLE_RGB, LANE_HUE_BINS, lane_palette
from mtp.data.scene import LEFT, RIGHT

_SIGNED_Y = ("future", "history")
_PALETTE = torch.as_tensor(lane_palette())                                     # (bins, 3) uint8
_CODE_OF_BIN = _PALETTE.to(torch.int64) @ torch.tensor([1 << 16, 1 << 8, 1])   # 24-bit colour codes
_BIN_OF_CODE = torch.argsort(_CODE_OF_BIN)                                     # bin of the i-th smallest code
_CODES = _CODE_OF_BIN[_BIN_OF_CODE]                                            # sorted
_LANE_MAX = int(_PALETTE.amax(1).min())       # every lane colour's largest channel: the palette's HSV value
assert bool((_PALETTE.amax(1) == _LANE_MAX).all())


def _lane_bins(pix: torch.Tensor):
    """Of (..., 3) uint8 pixels: a mask of the lane-coloured ones (only those whose largest channel is the
    palette's value are looked up) and their palette bins (N,)."""
    cand = pix.amax(-1) == _LANE_MAX
    rgb = pix[cand].to(torch.int64)
    code = rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2]
    codes = _CODES.to(pix.device)
    at = torch.searchsorted(codes, code).clamp_(max=len(codes) - 1)
    lane = codes[at] == code
    mask = cand.clone()
    mask[cand] = lane
    return mask, _BIN_OF_CODE.to(pix.device)[at[lane]]


def mirror_rasters(raster: torch.Tensor, u0: int) -> torch.Tensor:
    """(B, C, S, S) uint8 rasters mirrored about pixel column ``u0``, lane colours to their mirrored bins."""
    if raster.dtype != torch.uint8:
        raise TypeError(f"mirror_rasters: expected uint8 rasters, got {raster.dtype}")
    S = raster.shape[-1]
    out = torch.zeros_like(raster)
    # column c -> 2 u0 - c: the source columns [lo, hi] that land inside [0, S), reversed
    lo, hi = max(0, 2 * u0 - (S - 1)), min(S - 1, 2 * u0)
    out[..., 2 * u0 - hi:2 * u0 - lo + 1] = raster[..., lo:hi + 1].flip(-1)
    pix = out[:, :3].permute(0, 2, 3, 1)                                           # (B, S, S, 3), a view
    lane, b = _lane_bins(pix)
    if len(b):
        pix[lane] = _PALETTE.to(raster.device)[LANE_HUE_BINS - 1 - b]               # writes into out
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


def rotate_rasters(raster: torch.Tensor, u0: int, v0: int, angle: torch.Tensor) -> torch.Tensor:
    """(B, C, S, S) uint8 rasters of the world rotated about the actor's pixel ``(u0, v0)`` by ``angle`` (B,) rad
    (counter-clockwise in the actor frame), nearest pixel, 0 where the source pixel lies outside; lane colours
    ``round(angle / bin width)`` bins on."""
    B, C, S, _ = raster.shape
    c, s = torch.cos(angle).view(B, 1, 1), torch.sin(angle).view(B, 1, 1)
    grid = torch.arange(S, device=raster.device, dtype=torch.float32)
    du, dv = grid.view(1, 1, S) - u0, grid.view(1, S, 1) - v0                      # (1, 1, S) columns, (1, S, 1) rows
    us = torch.floor(u0 + 0.5 + c * du - s * dv)                                   # (B, S, S) source pixel
    vs = torch.floor(v0 + 0.5 + s * du + c * dv)
    inside = (us >= 0) & (us < S) & (vs >= 0) & (vs < S)
    flat = torch.where(inside, vs * S + us, S * S).long()                          # S * S: an empty pixel appended
    padded = torch.cat([raster.reshape(B, C, S * S), raster.new_zeros(B, C, 1)], 2)
    out = padded.gather(2, flat.view(B, 1, S * S).expand(B, C, S * S)).view(B, C, S, S)
    shift = torch.round(angle / (2 * torch.pi / LANE_HUE_BINS)).long()            # (B,) bins
    if bool((shift != 0).any()):
        pix = out[:, :3].permute(0, 2, 3, 1)                                       # a view
        lane, b = _lane_bins(pix)
        moved = (b + shift.view(B, 1, 1).expand(B, S, S)[lane]) % LANE_HUE_BINS
        pix[lane] = _PALETTE.to(raster.device)[moved]
    return out


def rotate_batch(batch: dict, max_angle: float, u0: int, v0: int, generator: torch.Generator | None = None) -> dict:
    """``batch`` with every sample's world rotated about its actor by an angle drawn (with ``generator``)
    uniformly in [-max_angle, max_angle] rad (:func:`rotate_samples`)."""
    n = len(batch["state"])
    angle = ((torch.rand(n, generator=generator) * 2 - 1) * float(max_angle)).to(batch["state"].device)
    return rotate_samples(batch, angle, u0, v0)


def rotate_samples(batch: dict, angle: torch.Tensor, u0: int, v0: int) -> dict:
    """``batch`` with sample ``b``'s world rotated about its actor by ``angle[b]`` rad (counter-clockwise in the
    actor frame): the raster about the actor's pixel ``(u0, v0)``, futures and history, future headings."""
    n = len(angle)
    out = dict(batch)
    out["raster"] = rotate_rasters(batch["raster"], u0, v0, angle)
    c, s = torch.cos(angle), torch.sin(angle)
    for key in _SIGNED_Y:
        if key in batch:
            v = batch[key]
            shape = (n,) + (1,) * (v.dim() - 2)
            x, y = v[..., 0], v[..., 1]
            out[key] = torch.stack([c.view(shape) * x - s.view(shape) * y, s.view(shape) * x + c.view(shape) * y],
                                   -1).to(v.dtype)
    if "future_heading" in batch:                  # 0 where invalid, as the samples have it
        h = batch["future_heading"]
        turned = h + angle.view((n,) + (1,) * (h.dim() - 1))
        valid = batch.get("future_valid")
        out["future_heading"] = (turned if valid is None else torch.where(valid.bool(), turned, h)).to(h.dtype)
    return out


# The layers layer dropout can leave out of a drawn raster (:func:`drop_raster_layers`).
DROPPABLE = ("drivable", "crosswalks", "lanes", "lane_direction", "actors", "history", "target")


def _code(rgb) -> int:
    return int(rgb[0]) << 16 | int(rgb[1]) << 8 | int(rgb[2])


def drop_raster_layers(raster: torch.Tensor, layer: str) -> torch.Tensor:
    """(B, C, S, S) uint8 rasters as drawn without ``layer`` (one of :data:`DROPPABLE`; the module docstring
    says where that is exact), a new tensor; channels past the RGB three are kept."""
    if raster.dtype != torch.uint8:
        raise TypeError(f"drop_raster_layers: expected uint8 rasters, got {raster.dtype}")
    if layer not in DROPPABLE:
        raise ValueError(f"layer dropout: unknown layer '{layer}'; expected one of {', '.join(DROPPABLE)}")
    out = raster.clone()
    pix = out[:, :3].permute(0, 2, 3, 1)                                           # (B, S, S, 3), a view
    road = torch.tensor(DRIVABLE_RGB, dtype=torch.uint8, device=raster.device)
    if layer in ("lanes", "lane_direction"):
        lane, _ = _lane_bins(pix)
        pix[lane] = road if layer == "lanes" else _PALETTE.to(raster.device)[LANE_HUE_BINS // 2]
        return out
    rgb = pix.to(torch.int32)
    r, g, b = rgb.unbind(-1)
    if layer == "drivable":
        pix[(r << 16 | g << 8 | b) == _code(DRIVABLE_RGB)] = 0
    elif layer == "crosswalks":
        pix[(r << 16 | g << 8 | b) == _code(CROSSWALK_RGB)] = road
    else:
        # other actors: ACTOR_RGB faded by the box's age (blue 0, green in the actor colour's ratio to red);
        # the target: grey levels, which only the road (DRIVABLE_RGB) and crosswalks (CROSSWALK_RGB) share
        actor = (b == 0) & (r > 0) & ((g * ACTOR_RGB[0] - r * ACTOR_RGB[1]).abs() <= ACTOR_RGB[0])
        grey = (r == g) & (g == b) & (r > 0) & (r != DRIVABLE_RGB[0]) & (r != CROSSWALK_RGB[0])
        if layer == "actors":
            hit = actor
        elif layer == "target":
            hit = grey
        else:                                                            # history: all but the newest boxes
            hit = (actor & (r < ACTOR_RGB[0])) | (grey & (r < 255))
        pix[hit] = road
    return out


def layer_dropout_batch(batch: dict, shares: dict, generator: torch.Generator | None = None) -> dict:
    """``batch`` with, for every ``layer: share`` of ``shares``, that share of its samples (drawn with
    ``generator``, layer by layer in the order given) drawn without the layer (:func:`drop_raster_layers`)."""
    n = len(batch["state"])
    raster = batch["raster"]
    for layer, p in shares.items():
        pick = (torch.rand(n, generator=generator) < float(p)).nonzero(as_tuple=True)[0].to(raster.device)
        if len(pick):
            if raster is batch["raster"]:
                raster = raster.clone()
            raster[pick] = drop_raster_layers(raster[pick], layer)
    return batch if raster is batch["raster"] else {**batch, "raster": raster}
