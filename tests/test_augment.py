"""mtp.data.augment: a mirrored sample is the sample of the mirrored world; a rotated one that of the world
rotated about its actor."""
import dataclasses
from functools import partial

import numpy as np
import pytest
import torch
from conftest import tiny_model, train_cfg

from mtp.data.augment import (drop_raster_layers, layer_dropout_batch, mirror_batch, mirror_rasters, rotate_batch,
                              rotate_rasters, rotate_samples)
from mtp.data.raster import CROSSWALK_RGB, DRIVABLE_RGB, LANE_HUE_BINS, RasterConfig, SceneRasterizer, lane_palette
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


def _moved_world(scene, points, heading, vectors, swap_sides=False):
    """The scene with every map point and position through ``points``, velocities through ``vectors`` and the
    headings ``heading`` (N, T); a lane's left and right boundaries swapped with ``swap_sides`` (a mirror)."""
    m = scene.map
    left, right = ("right_boundary", "left_boundary") if swap_sides else ("left_boundary", "right_boundary")
    lanes = {k: dataclasses.replace(ln, centerline=points(ln.centerline), left_boundary=points(getattr(ln, left)),
                                    right_boundary=points(getattr(ln, right))) for k, ln in m.lanes.items()}
    vmap = dataclasses.replace(m, lanes=lanes, drivable_areas=[points(p) for p in m.drivable_areas],
                               crosswalks=[points(p) for p in m.crosswalks])
    tr = scene.tracks
    tracks = dataclasses.replace(tr, position=points(tr.position), heading=heading,
                                 velocity=None if tr.velocity is None else vectors(tr.velocity))
    return dataclasses.replace(scene, map=vmap, tracks=tracks, maneuver_probs=None)


def mirrored_world(scene):
    """The scene reflected about the world x axis (y -> -y, headings negated): every actor's frame mirrored."""
    return _moved_world(scene, _flip, -scene.tracks.heading, _flip, swap_sides=True)


def _within_a_pixel(got, want):
    """(S, S) bool: each pixel of ``got`` (C, S, S) has its colour in ``want`` at most one pixel away."""
    near = torch.zeros(got.shape[-2:], dtype=torch.bool)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            near |= (got == torch.roll(want, (dy, dx), (1, 2))).all(0)
    return near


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
    near = _within_a_pixel(got[0], want[0])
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


@pytest.mark.parametrize("lever", ["mirror", "rotate", "layer_dropout"])
def test_training_step_learns_from_the_augmented_batch_and_checks_the_setting(lever):
    model = tiny_model(2, 5, MTPLoss(), raster_size=16)
    model.mirror_column, model.actor_row = 8, 12
    if lever == "mirror":
        model.mirror = 1.0
        augment, match, bad = (lambda b: mirror_batch(b, 1.0, 8)), r"model.mirror must be in \[0, 1\]", {"mirror": 2.0}
    elif lever == "layer_dropout":
        model.layer_dropout = {"drivable": 1.0}
        augment, match, bad = (lambda b: layer_dropout_batch(b, {"drivable": 1.0})), "model.layer_dropout", \
            {"layer_dropout": {"road": 0.5}}
    else:
        model.rotate = np.radians(5.0)
        draw = torch.Generator().manual_seed((torch.initial_seed() + 1) % 2**63)     # step 0's draw
        augment = (lambda b: rotate_batch(b, np.radians(5.0), 8, 12, draw))
        match, bad = r"model.rotate_deg must be in \[0, 45\]", {"rotate_deg": -1}
    g = torch.Generator().manual_seed(3)
    batch = {"raster": torch.randint(0, 255, (4, 3, 16, 16), dtype=torch.uint8, generator=g),
             "state": torch.randn(4, 3, generator=g), "future": torch.randn(4, 5, 2, generator=g).cumsum(1),
             "future_valid": torch.ones(4, 5, dtype=torch.bool)}
    batch["raster"][:, :, :8, :8] = torch.tensor(DRIVABLE_RGB, dtype=torch.uint8).view(3, 1, 1)   # some road
    model.log = lambda *a, **k: None
    with torch.no_grad():
        loss = model.training_step(batch, 0)
        want = model._step(augment(batch))[1]["loss"]
        plain = model._step(batch)[1]["loss"]
    assert torch.allclose(loss, want) and not torch.allclose(loss, plain)
    with pytest.raises(ValueError, match=match):
        TrajectoryPredictor(create_backbone("tiny_cnn"), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)),
                            MTPLoss(), optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=16, **bad)


def test_a_training_with_mirrored_rotated_and_layer_dropped_samples_runs_and_records_them(tmp_path, shared_data_dir):
    train(train_cfg(tmp_path / "r", shared_data_dir, "trainer.max_steps=3", "trainer.limit_val_batches=1",
                    "logger=none", "model.mirror=0.5", "model.rotate_deg=5",
                    "model.layer_dropout.crosswalks=0.5"))
    ckpt = torch.load(tmp_path / "r" / "checkpoints" / "last.ckpt", weights_only=True, map_location="cpu")
    hp = ckpt["hyper_parameters"]
    assert hp["mirror"] == 0.5 and hp["rotate_deg"] == 5 and hp["actor_row"] == 0.75 and ckpt["global_step"] == 3
    assert hp["layer_dropout"]["crosswalks"] == 0.5 and sum(hp["layer_dropout"].values()) == 0.5


def _rotate_about(a, centre, angle):
    a = np.array(a, float, copy=True)
    c, s = np.cos(angle), np.sin(angle)
    d = a[..., :2] - centre
    a[..., 0], a[..., 1] = centre[0] + c * d[..., 0] - s * d[..., 1], centre[1] + s * d[..., 0] + c * d[..., 1]
    return a


def rotated_world(scene, n, t, angle):
    """The scene rotated by ``angle`` about actor ``n``'s position at ``t``, every heading with it but the actor's
    own at t (the frame it is seen in): its world turned by ``angle`` in its frame."""
    heading = scene.tracks.heading + angle
    heading[n, t] = scene.tracks.heading[n, t]
    return _moved_world(scene, partial(_rotate_about, centre=scene.tracks.position[n, t].copy(), angle=angle),
                        heading, partial(_rotate_about, centre=np.zeros(2), angle=angle))


@pytest.mark.parametrize("angle_deg", [10.0, -20.0])   # whole lane-colour bins: the rotated world's own colours
def test_rotated_raster_and_future_are_those_of_the_world_rotated_about_the_actor(av2_dir, angle_deg):
    from mtp.data.sources.av2 import AV2Source

    scene = AV2Source(av2_dir).load("0a1e6f0a-1817-4a98-b02e-db8c9327d151")
    cfg = RasterConfig(size=128, resolution=0.46875)
    samples = SampleConfig(future_state=True)
    s = cut_samples(scene, samples)
    n, t = int(s["track_index"][0]), int(s["t"][0])
    ctx = cfg.context()
    u0, v0 = int(round(ctx.u0)), int(round(ctx.v0))
    a = np.radians(angle_deg)
    world = rotated_world(scene, n, t, a)
    got = rotate_rasters(_raster(scene, cfg, n, t), u0, v0, torch.tensor([a]))
    want = _raster(world, cfg, n, t)
    # nearest-pixel resampling against OpenCV's drawing of the rotated world: a drawn pixel counts as matched when
    # the rendered rotated world has its colour within one pixel; the source pixels outside the image come back empty
    near = _within_a_pixel(got[0], want[0])
    drawn = (got[0] > 0).any(0)
    unrotated = _raster(scene, cfg, n, t)[0]
    plain = _within_a_pixel(unrotated, want[0])
    assert near[drawn].float().mean() > 0.97 > plain[(unrotated > 0).any(0)].float().mean()
    # the futures, history and future headings are those cut from the rotated world
    r = cut_samples(world, samples)
    k = int(np.flatnonzero((r["track_index"] == n) & (r["t"] == t))[0])
    batch = {"raster": _raster(scene, cfg, n, t), "state": torch.from_numpy(s["state"][:1]),
             **{key: torch.from_numpy(s[key][:1]) for key in ("future", "history", "future_heading", "future_valid")}}
    out = rotate_samples(batch, torch.tensor([a], dtype=torch.float32), u0, v0)
    for key in ("future", "history", "future_heading"):
        assert np.allclose(out[key][0].numpy(), r[key][k], atol=1e-4), key
    assert torch.equal(out["state"], batch["state"])                  # speed, acceleration, heading rate kept
    assert torch.equal(out["raster"], got)


def test_rotate_batch_draws_an_angle_per_sample_within_the_bound():
    g = torch.Generator().manual_seed(0)
    B, S, H = 64, 9, 5
    batch = {"raster": torch.randint(0, 255, (B, 3, S, S), dtype=torch.uint8, generator=g),
             "state": torch.randn(B, 3, generator=g), "future": torch.randn(B, H, 2, generator=g),
             "future_heading": torch.zeros(B, H), "future_valid": torch.rand(B, H, generator=g) > 0.2}
    out = rotate_batch(batch, np.radians(5.0), 4, 6, torch.Generator().manual_seed(1))
    fv = batch["future_valid"]
    angle = torch.atan2(out["future"][..., 1], out["future"][..., 0]) - torch.atan2(batch["future"][..., 1],
                                                                                    batch["future"][..., 0])
    angle = (angle + np.pi) % (2 * np.pi) - np.pi                     # (B, H): one angle a sample
    assert torch.allclose(angle, angle[:, :1].expand(B, H), atol=1e-5)
    assert angle.abs().max() <= np.radians(5.0) + 1e-6 and angle[:, 0].std() > np.radians(2.0)
    assert torch.allclose(out["future"].norm(dim=-1), batch["future"].norm(dim=-1), atol=1e-5)
    assert torch.allclose(out["future_heading"][fv], angle[fv], atol=1e-5) and (out["future_heading"][~fv] == 0).all()
    # the actor's pixel stays, and an angle of 0 is the raster itself
    assert torch.equal(out["raster"][:, :, 6, 4], batch["raster"][:, :, 6, 4])
    assert torch.equal(rotate_rasters(batch["raster"], 4, 6, torch.zeros(B)), batch["raster"])
    # a quarter turn: the pixel one row ahead of the actor (x forward) goes one column to its left (+y)
    # and a lane colour nine 10-degree bins on
    pal = torch.as_tensor(lane_palette())
    img = torch.zeros(1, 3, 9, 9, dtype=torch.uint8)
    img[0, :, 5, 4] = 7
    img[0, :, 6, 2] = pal[30]                      # two columns left of the actor: ends two rows behind it
    out = rotate_rasters(img, 4, 6, torch.tensor([np.pi / 2]))[0]
    assert (out > 0).any(0).nonzero().tolist() == [[6, 3], [8, 4]]
    assert out[:, 6, 3].tolist() == [7, 7, 7] and torch.equal(out[:, 8, 4], pal[(30 + 9) % LANE_HUE_BINS])


@pytest.mark.parametrize("layer", ["drivable", "crosswalks", "lanes", "lane_direction", "actors", "history",
                                   "target"])
def test_a_raster_with_a_layer_dropped_is_the_one_drawn_without_it(av2_dir, layer):
    from mtp.data.sources.av2 import AV2Source

    scene = AV2Source(av2_dir).load("0a1e6f0a-1817-4a98-b02e-db8c9327d151")
    cfg = RasterConfig(size=128, resolution=0.46875)
    s = cut_samples(scene, SampleConfig())
    picks = np.linspace(0, len(s["t"]) - 1, 6).astype(int)            # six samples of the scene
    full = torch.cat([_raster(scene, cfg, int(s["track_index"][k]), int(s["t"][k])) for k in picks])
    without = dataclasses.replace(cfg, drop_layers=(layer,))
    want = torch.cat([_raster(scene, without, int(s["track_index"][k]), int(s["t"][k])) for k in picks])
    got = drop_raster_layers(full, layer)
    changed = (want != full).any(1)                                  # (B, S, S): the pixels the layer held
    assert changed.sum() > 20, "the scene draws the layer"
    same = (got == want).all(1)
    # exact for the drivable area and the lane directions; the road's colour under the other layers, which
    # differs from the raster drawn without them where they lie off the drivable area (a third of this AV2 scene's
    # crosswalk pixels) or over another layer (actors over lanes)
    exact = layer in ("drivable", "lane_direction")
    assert same[changed].float().mean() > (0.999 if exact else 0.65)
    assert same.float().mean() > 0.98 and same.float().mean() > (full == want).all(1).float().mean()
    assert torch.equal(full, torch.cat([_raster(scene, cfg, int(s["track_index"][k]), int(s["t"][k])) for k in picks]))


def test_layer_dropout_batch_drops_a_share_of_the_samples_and_checks_its_input():
    pal = torch.as_tensor(lane_palette())
    img = torch.zeros(200, 3, 4, 4, dtype=torch.uint8)
    img[:, :, 0, 0] = torch.tensor(CROSSWALK_RGB, dtype=torch.uint8)
    img[:, :, 1, 1] = pal[3]
    batch = {"raster": img, "state": torch.zeros(200, 3)}
    out = layer_dropout_batch(batch, {"crosswalks": 0.25, "lane_direction": 1.0}, torch.Generator().manual_seed(0))
    dropped = (out["raster"][:, :, 0, 0] == torch.tensor(DRIVABLE_RGB, dtype=torch.uint8)).all(1)
    assert 30 < int(dropped.sum()) < 70 and torch.equal(img, batch["raster"])       # the input is left alone
    assert (out["raster"][:, :, 1, 1] == pal[LANE_HUE_BINS // 2]).all()
    assert layer_dropout_batch(batch, {"crosswalks": 0.0})["raster"] is img
    with pytest.raises(ValueError, match="unknown layer 'road'"):
        drop_raster_layers(img, "road")
    with pytest.raises(ValueError, match=r"model.layer_dropout: expected layer: share .* got \{'crosswalks': 1.5\}"):
        TrajectoryPredictor(create_backbone("tiny_cnn"), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)),
                            MTPLoss(), optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=16,
                            layer_dropout={"crosswalks": 1.5})
