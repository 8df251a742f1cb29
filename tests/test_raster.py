import numpy as np
import pytest

from mtp.data.raster import (ACTOR_RGB, DRIVABLE_RGB, LAYERS, TARGET_RGB, RasterConfig, RenderContext,
                             SceneRasterizer, lane_palette)
from mtp.data.samples import SampleConfig, cut_samples
from mtp.data.scene import VEHICLE, LaneSegment, Scene, Tracks, VectorMap
from mtp.geometry import transform_points


def test_render_context_places_points_ahead_up_and_left_left():
    ctx = RenderContext(size=300, resolution=0.2, actor_position=(0.5, 0.75))
    ahead = transform_points(ctx.raster_from_actor, np.array([[10.0, 0.0]]))[0]
    left = transform_points(ctx.raster_from_actor, np.array([[0.0, 3.0]]))[0]
    assert ahead == pytest.approx([150.0, 225.0 - 50.0])  # 10 m / 0.2 m/px = 50 px up
    assert left[0] < 150.0 and left[1] == pytest.approx(225.0)
    # World -> raster for an actor heading north (+y world): world +y is up in the image.
    M = ctx.raster_from_world([100.0, 50.0], np.pi / 2)
    assert transform_points(M, np.array([[100.0, 60.0]]))[0] == pytest.approx([150.0, 175.0])
    assert transform_points(M, np.array([[95.0, 50.0]]))[0][0] == pytest.approx(125.0)  # west is its left
    assert ctx.field_of_view_m == pytest.approx(60.0)


def _two_lane_scene(history_steps=10):
    """Actor at the origin heading +x on a lane going +x; an opposite lane at y = +4 m;
    a second vehicle 12 m ahead moving +x at 5 m/s."""
    xs = np.linspace(-40, 60, 51)
    fwd = np.stack([xs, np.zeros_like(xs)], 1)
    back = np.stack([xs[::-1], np.full_like(xs, 4.0)], 1)
    lanes = {1: LaneSegment(1, fwd, fwd + [0, 1.75], fwd - [0, 1.75]),
             2: LaneSegment(2, back, back + [0, 1.75], back - [0, 1.75])}
    vmap = VectorMap(lanes, [np.array([[-40, -4], [60, -4], [60, 8], [-40, 8.0]])], [])
    T = history_steps + 1
    t = np.arange(T) * 0.1
    pos = np.zeros((2, T, 2))
    pos[0, :, 0] = (t - t[-1]) * 5.0          # actor ends at the origin
    pos[1, :, 0] = 12.0 + (t - t[-1]) * 5.0   # other ends 12 m ahead
    tracks = Tracks(ids=["a", "b"], object_type=[VEHICLE] * 2, position=pos, heading=np.zeros((2, T)),
                    valid=np.ones((2, T), bool), size=np.array([[4.0, 2.0], [4.0, 2.0]]), category=np.full(2, 2))
    return Scene("hand", "test", 0.1, vmap, tracks)


def test_lanes_coloured_by_relative_direction_and_history_fades():
    cfg = RasterConfig(size=300, resolution=0.2, history_frames=10)
    scene = _two_lane_scene()
    img = SceneRasterizer(scene, cfg).render(0, 10)
    ctx = cfg.context()
    pal = lane_palette()
    # Sample the lane pixels 30 m ahead (away from the boxes).
    u_same, v = np.round(transform_points(ctx.raster_from_actor, np.array([[30.0, 0.0]]))[0]).astype(int)
    u_opp, _ = np.round(transform_points(ctx.raster_from_actor, np.array([[30.0, 4.0]]))[0]).astype(int)
    same, opp = img[v, u_same], img[v, u_opp]
    assert tuple(same) == tuple(pal[len(pal) // 2])      # relative direction 0
    assert tuple(opp) in {tuple(pal[0]), tuple(pal[-1])}  # relative direction +-pi
    assert not np.array_equal(same, opp)
    # Target at the centre in full colour; the other vehicle's oldest box (0.9 s ago, 4.5 m
    # behind its current centre) is dimmer than its current one.
    u0, v0 = int(ctx.u0), int(ctx.v0)
    assert tuple(img[v0, u0]) == TARGET_RGB
    cur = np.round(transform_points(ctx.raster_from_actor, np.array([[12.0 + 1.9, 0.0]]))[0]).astype(int)
    old = np.round(transform_points(ctx.raster_from_actor, np.array([[12.0 - 4.5 - 1.9, 0.0]]))[0]).astype(int)
    assert tuple(img[cur[1], cur[0]]) == ACTOR_RGB
    assert 0 < img[old[1], old[0]].sum() < img[cur[1], cur[0]].sum()


def _colours(img) -> set:
    return {tuple(int(c) for c in px) for px in img.reshape(-1, 3)}


def test_dropped_layers_leave_exactly_their_pixels_out():
    scene = _two_lane_scene()
    pal = {tuple(int(c) for c in rgb) for rgb in lane_palette()}
    fade = {tuple(int(round(c * f)) for c in ACTOR_RGB) for f in (np.arange(9) + 1) / 10}   # the older boxes
    full = SceneRasterizer(scene, RasterConfig(size=300, resolution=0.2)).render(0, 10)
    assert DRIVABLE_RGB in _colours(full) and ACTOR_RGB in _colours(full) and len(pal & _colours(full)) == 2
    assert fade & _colours(full)

    def drawn(*layers):
        return SceneRasterizer(scene, RasterConfig(size=300, resolution=0.2, drop_layers=layers)).render(0, 10)

    assert DRIVABLE_RGB not in _colours(drawn("drivable"))
    assert not pal & _colours(drawn("lanes"))
    one = pal & _colours(drawn("lane_direction"))         # both lanes drawn, in the along-heading colour
    assert one == {tuple(int(c) for c in lane_palette()[len(lane_palette()) // 2])}
    assert (drawn("lane_direction").any(-1) == full.any(-1)).all()          # the same pixels, other colours
    no_actors = _colours(drawn("actors"))
    assert ACTOR_RGB not in no_actors and not fade & no_actors and TARGET_RGB in no_actors
    no_history = _colours(drawn("history"))
    assert ACTOR_RGB in no_history and not fade & no_history
    assert TARGET_RGB not in _colours(drawn("target"))
    # nothing dropped is the paper's raster, pixel for pixel; dropping everything leaves nothing
    assert np.array_equal(drawn(), full)
    assert not drawn(*LAYERS).any()


def test_unknown_layer_is_one_line_naming_the_field():
    with pytest.raises(ValueError, match=r"raster.drop_layers: unknown layer\(s\) road; expected any of drivable"):
        RasterConfig(drop_layers=("road",))


def test_synthetic_and_av2_scenes_render(synthetic_scene, av2_dir):
    from mtp.data.sources.av2 import AV2Source

    cfg = RasterConfig(size=96, resolution=0.625)
    scenes = [synthetic_scene] + [AV2Source(av2_dir).load(s) for s in ("0a1e6f0a-1817-4a98-b02e-db8c9327d151",
                                                                        "00a0ec58-1fb9-4a2b-bfd7-f4e5da7a9eff")]
    for scene in scenes:
        s = cut_samples(scene, SampleConfig())
        assert len(s["t"]) > 0, scene.id
        img = SceneRasterizer(scene, cfg).render(int(s["track_index"][0]), int(s["t"][0]))
        assert img.shape == (96, 96, 3) and img.dtype == np.uint8
        assert (img == (70, 70, 70)).all(-1).mean() > 0.05, f"{scene.id}: no drivable area drawn"
        assert (img == TARGET_RGB).all(-1).any(), f"{scene.id}: target actor missing"


def test_render_rejects_invalid_step(av2_dir):
    from mtp.data.sources.av2 import AV2Source

    scene = AV2Source(av2_dir).load("0a0af725-fbc3-41de-b969-3be718f694e2")  # test split: 50 steps
    r = SceneRasterizer(scene, RasterConfig(size=32, resolution=2.0))
    with pytest.raises(ValueError, match="not valid at step 80"):
        r.render(0, 80)


def _lane_path_world(scene, track, t, points_actor):
    """Actor-frame points -> world frame for ``track`` at ``t``."""
    from mtp.geometry import actor_from_world

    M = np.linalg.inv(actor_from_world(scene.tracks.position[track, t], scene.tracks.heading[track, t]))
    return transform_points(M, points_actor)


def test_followed_lane_is_drawn_where_the_lane_is():
    from mtp.data.raster import FOLLOWED_LANE_RGB

    scene = _two_lane_scene()
    # A path that goes 20 m ahead, then bends left across the other lane.
    path_actor = np.array([[0.0, 0.0], [20.0, 0.0], [30.0, 8.0]])
    path = _lane_path_world(scene, 0, 10, path_actor)
    base = SceneRasterizer(scene, RasterConfig()).render(0, 10)
    over = SceneRasterizer(scene, RasterConfig(followed_lane="overlay")).render(0, 10, lane_path=path)
    chan = SceneRasterizer(scene, RasterConfig(followed_lane="channel", channels=4)).render(0, 10, lane_path=path)
    ctx = RasterConfig().context()
    on = np.round(transform_points(ctx.raster_from_actor, np.array([[25.0, 4.0], [3.0, 0.0]]))).astype(int)
    off = np.round(transform_points(ctx.raster_from_actor, np.array([[20.0, -6.0], [40.0, 0.0]]))).astype(int)
    for u, v in on:
        assert tuple(over[v, u]) == FOLLOWED_LANE_RGB and chan[v, u, 3] == 255
    for u, v in off:
        assert tuple(over[v, u]) == tuple(base[v, u]) and chan[v, u, 3] == 0
    assert chan.shape == (300, 300, 4) and np.array_equal(chan[..., :3], base)   # RGB untouched in channel mode
    u0, v0 = int(ctx.u0), int(ctx.v0)
    assert tuple(over[v0, u0]) == TARGET_RGB                                       # the actor is drawn on top


def test_followed_lane_settings_are_checked():
    with pytest.raises(ValueError, match="raster.channels must be 4"):
        RasterConfig(followed_lane="channel")
    with pytest.raises(ValueError, match="raster.followed_lane must be one of"):
        RasterConfig(followed_lane="pink")
    with pytest.raises(ValueError, match="needs the lane path"):
        SceneRasterizer(_two_lane_scene(), RasterConfig(followed_lane="overlay")).render(0, 10)


def _reference_lanes(rz, M, heading, size):
    """Every lane segment of the map drawn with no culling, one call per colour bin in ascending
    order (the definition the culled, heading-sorted lane layer must reproduce pixel for pixel)."""
    import cv2

    from mtp.data.raster import LANE_HUE_BINS, SHIFT
    from mtp.geometry import wrap_angle

    img = np.zeros((size, size, 3), np.uint8)
    px = np.round((rz.segments @ M[:2, :2].T + M[:2, 2]) * (1 << SHIFT)).astype(np.int32)
    bins = ((wrap_angle(rz.seg_heading - heading) + np.pi) * (LANE_HUE_BINS / (2 * np.pi))).astype(int) % LANE_HUE_BINS
    for b in np.unique(bins):
        cv2.polylines(img, px[bins == b], False, rz.palette[b], rz.cfg.lane_thickness, cv2.LINE_8, SHIFT)
    return img


@pytest.mark.parametrize("size,resolution,thickness", [(300, 0.2, 1), (64, 1.0, 2)])
def test_culled_lane_layer_equals_drawing_every_segment(size, resolution, thickness):
    """The per-cell candidate lists and the pixel cull drop only segments that cannot reach the image:
    at random poses (cell edges, every heading, off the map) the lanes equal a drawing without culling."""
    from mtp.data.sources.town import build_town

    town = build_town(np.random.default_rng(3), grid=(3, 3), block_m=(40.0, 50.0))
    tracks = Tracks(ids=["a"], object_type=[VEHICLE], position=np.zeros((1, 2, 2)), heading=np.zeros((1, 2)),
                    valid=np.ones((1, 2), bool), size=np.array([[4.5, 2.0]]), category=np.full(1, 2))
    rz = SceneRasterizer(Scene("town", "test", 0.1, town.map, tracks),
                         RasterConfig(size=size, resolution=resolution, lane_thickness=thickness))
    pts = np.concatenate([ln.centerline for ln in town.map.lanes.values()])
    lo, hi = pts.min(0) - 40.0, pts.max(0) + 40.0
    rng = np.random.default_rng(0)
    drew = 0
    for k in range(60):
        centre = rng.uniform(lo, hi)
        if k % 3 == 0:   # on a cell corner
            centre = np.round(centre / 8.0) * 8.0
        heading = float(rng.uniform(-np.pi, np.pi)) if k % 5 else float(np.pi * (k % 2) - 1e-12)
        M = rz.ctx.raster_from_world(centre, heading)
        img = np.zeros((size, size, 3), np.uint8)
        rz._lane_layer(img, M, centre, heading)
        ref = _reference_lanes(rz, M, heading, size)
        assert np.array_equal(img, ref), f"pose {k}: {centre}, {heading}"
        drew += int(ref.any())
    assert drew > 20   # most poses see lanes: the comparison is not between empty images
