"""mtp.data.augment: a mirrored sample is the sample of the mirrored world."""
import dataclasses
from functools import partial

import numpy as np
import pytest
import torch
from conftest import tiny_model, train_cfg

from mtp.data.augment import mirror_batch, mirror_rasters
from mtp.data.raster import LANE_HUE_BINS, RasterConfig, SceneRasterizer, lane_palette
from mtp.data.samples import SampleConfig, cut_samples
from mtp.data.scene import LEFT, RIGHT, STRAIGHT
from mtp.models.backbones import create_backbone
from mtp.models.head import MultiModalHead
from mtp.models.losses import MTPLoss
from mtp.models.module import TrajectoryPredictor
from mtp.run.train import train


def _flip(a):
    a = np.array(a, float, copy=True)
    a[..., 1] = -a[..., 1]
    return a


def mirrored_world(scene):
    """The scene reflected about the world x axis (y -> -y, headings negated): every actor's frame mirrored."""
    m = scene.map
    lanes = {k: dataclasses.replace(ln, centerline=_flip(ln.centerline), left_boundary=_flip(ln.right_boundary),
                                    right_boundary=_flip(ln.left_boundary)) for k, ln in m.lanes.items()}
    vmap = dataclasses.replace(m, lanes=lanes, drivable_areas=[_flip(p) for p in m.drivable_areas],
                               crosswalks=[_flip(p) for p in m.crosswalks])
    tr = scene.tracks
    tracks = dataclasses.replace(tr, position=_flip(tr.position), heading=-tr.heading,
                                 velocity=None if tr.velocity is None else _flip(tr.velocity))
    return dataclasses.replace(scene, map=vmap, tracks=tracks, maneuver_probs=None)


def _raster(scene, cfg, n, t):
    return torch.from_numpy(SceneRasterizer(scene, cfg).render(n, t)).permute(2, 0, 1)[None]


@pytest.mark.parametrize("size,resolution", [(300, 0.2), (128, 0.46875)])
def test_mirrored_raster_is_the_raster_of_the_mirrored_world(av2_dir, size, resolution):
    from mtp.data.sources.av2 import AV2Source

    scene = AV2Source(av2_dir).load("0a1e6f0a-1817-4a98-b02e-db8c9327d151")
    cfg = RasterConfig(size=size, resolution=resolution)
    s = cut_samples(scene, SampleConfig())
    n, t = int(s["track_index"][0]), int(s["t"][0])
    u0 = int(round(cfg.context().u0))
    got = mirror_rasters(_raster(scene, cfg, n, t), u0)
    want = _raster(mirrored_world(scene), cfg, n, t)
    inside = torch.ones(size, dtype=torch.bool)
    inside[: max(0, 2 * u0 - (size - 1))] = False               # columns mirrored in from outside the image
    # OpenCV's 1-px lines are not mirror-symmetric (their rounding at ties), and where lanes cross the colour drawn
    # last wins (ascending bins, which the mirror reverses): a pixel counts as matched when the rendered mirror
    # world has its colour within one pixel
    near = torch.zeros(size, size, dtype=torch.bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= (got[0] == torch.roll(want[0], (dy, dx), (1, 2))).all(0)
    drawn = (got[0] > 0).any(0) & inside
    assert near[drawn].float().mean() > 0.98
    areas = (got[0] != want[0]).any(0)[:, inside].float().mean()
    assert 0 < areas < 0.03                                     # not the same image by accident
    # lane colours went to their mirrored bins: about as many pixels of each colour in both (a lane exactly against
    # the heading, +-180 deg, falls in the first or the last bin by rounding: those two are one here)
    pal = lane_palette()

    def counts(img):
        c = np.array([(img[0].permute(1, 2, 0).numpy() == pal[b]).all(-1).sum() for b in range(LANE_HUE_BINS)])
        return np.concatenate([[c[0] + c[-1]], c[1:-1]])
    a, b = counts(got), counts(want)
    flipped_only = counts(torch.flip(_raster(scene, cfg, n, t), (-1,)))   # the mirror without the recolouring
    assert np.abs(a - b).sum() <= 0.2 * b.sum() < 0.2 * np.abs(flipped_only - b).sum() and b.sum() > 100
    # mirroring twice is the raster itself, but for the columns that went out of the image
    once = _raster(scene, cfg, n, t)
    twice = mirror_rasters(mirror_rasters(once, u0), u0)
    assert torch.equal(twice[..., inside], once[..., inside])


def test_mirror_batch_changes_exactly_the_signed_quantities():
    g = torch.Generator().manual_seed(0)
    B, S, H = 6, 8, 4
    batch = {"raster": torch.randint(0, 255, (B, 3, S, S), dtype=torch.uint8, generator=g),
             "state": torch.randn(B, 3, generator=g), "future": torch.randn(B, H, 2, generator=g),
             "history": torch.randn(B, 3, 2, generator=g), "future_heading": torch.randn(B, H, generator=g),
             "heading_change": torch.randn(B, generator=g),
             "maneuver": torch.tensor([LEFT, STRAIGHT, RIGHT, LEFT, RIGHT, STRAIGHT], dtype=torch.int8),
             "maneuver_probs": torch.rand(B, 3, generator=g), "future_valid": torch.ones(B, H, dtype=torch.bool)}
    assert mirror_batch(batch, 0.0, 4) is batch
    out = mirror_batch(batch, 1.0, 4)
    assert torch.equal(out["state"][:, :2], batch["state"][:, :2]) and torch.equal(out["state"][:, 2],
                                                                                   -batch["state"][:, 2])
    assert torch.equal(out["future"][..., 0], batch["future"][..., 0])
    assert torch.equal(out["future"][..., 1], -batch["future"][..., 1])
    assert torch.equal(out["history"][..., 1], -batch["history"][..., 1])
    assert torch.equal(out["future_heading"], -batch["future_heading"])
    assert out["maneuver"].tolist() == [RIGHT, STRAIGHT, LEFT, RIGHT, LEFT, STRAIGHT]
    assert torch.equal(out["maneuver_probs"][:, [2, 1, 0]], batch["maneuver_probs"])
    assert torch.equal(out["future_valid"], batch["future_valid"])
    # column c -> 2*u0 - c; columns 1..7 come from 7..1, column 0 from outside: empty
    assert (out["raster"][..., 0] == 0).all()
    assert torch.equal(out["raster"][..., 1:], batch["raster"][..., 1:].flip(-1))   # no lane colour among them
    twice = mirror_batch(out, 1.0, 4)
    for key in ("state", "future", "history", "maneuver", "maneuver_probs", "future_heading"):
        assert torch.equal(twice[key], batch[key]), key
    # a share p: the picked samples mirrored, the others the same objects' values
    some = mirror_batch(batch, 0.5, 4, torch.Generator().manual_seed(1))
    picked = some["future"][:, 0, 1] != batch["future"][:, 0, 1]
    assert 0 < picked.sum() < B
    assert torch.equal(some["raster"][~picked], batch["raster"][~picked])


def test_mirror_rasters_recolours_lanes_only():
    pal = torch.as_tensor(lane_palette())
    img = torch.zeros(1, 3, 5, 5, dtype=torch.uint8)
    img[0, :, 2, 1] = pal[2]                      # a lane pixel of bin 2, one column left of u0 = 2
    img[0, :, 0, 3] = torch.tensor([70, 70, 70], dtype=torch.uint8)   # drivable grey
    out = mirror_rasters(img, 2)
    assert torch.equal(out[0, :, 2, 3], pal[LANE_HUE_BINS - 1 - 2])    # mirrored column, mirrored bin
    assert torch.equal(out[0, :, 0, 1], torch.tensor([70, 70, 70], dtype=torch.uint8))
    assert int(out.sum()) == int(pal[LANE_HUE_BINS - 3].sum()) + 210
    with pytest.raises(TypeError, match="uint8"):
        mirror_rasters(img.float(), 2)


def test_training_step_learns_from_the_mirrored_batch_and_checks_the_share():
    model = tiny_model(2, 5, MTPLoss(), raster_size=16)
    model.mirror, model.mirror_column = 1.0, 8
    g = torch.Generator().manual_seed(3)
    batch = {"raster": torch.randint(0, 255, (4, 3, 16, 16), dtype=torch.uint8, generator=g),
             "state": torch.randn(4, 3, generator=g), "future": torch.randn(4, 5, 2, generator=g).cumsum(1),
             "future_valid": torch.ones(4, 5, dtype=torch.bool)}
    model.log = lambda *a, **k: None
    with torch.no_grad():
        loss = model.training_step(batch, 0)
        want = model._step(mirror_batch(batch, 1.0, 8))[1]["loss"]
        plain = model._step(batch)[1]["loss"]
    assert torch.allclose(loss, want) and not torch.allclose(loss, plain)
    with pytest.raises(ValueError, match=r"model.mirror must be in \[0, 1\]"):
        TrajectoryPredictor(create_backbone("tiny_cnn"), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)),
                            MTPLoss(), optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=16, mirror=2.0)


def test_a_training_with_mirrored_samples_runs_and_records_its_share(tmp_path, shared_data_dir):
    train(train_cfg(tmp_path / "r", shared_data_dir, "trainer.max_steps=3", "trainer.limit_val_batches=1",
                    "logger=none", "model.mirror=0.5"))
    ckpt = torch.load(tmp_path / "r" / "checkpoints" / "last.ckpt", weights_only=True, map_location="cpu")
    assert ckpt["hyper_parameters"]["mirror"] == 0.5 and ckpt["global_step"] == 3
