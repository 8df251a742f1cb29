"""Looking at predictions: the world-frame scene picture (geometry checked pixel by pixel),
visualize.py on real and synthetic scenes (PNG, GIF, bad input), and the validation pictures a
training run logs to TensorBoard or writes as PNG with the CSV logger."""
import cv2
import matplotlib
import numpy as np
import pytest

from conftest import cli, train_cfg, user_error
from mtp.data.scene import VEHICLE, LaneSegment, Scene, Tracks, VectorMap
from mtp.evaluation.pictures import (PROB_CMAP, SceneCanvas, figure_rgb, mode_colors, prediction_picture,
                                     scene_figure)
from mtp.data.raster import RenderContext


def _straight_scene():
    """One vehicle driving +x at 10 m/s along a lane, 30 steps at 10 Hz; 'now' is step 10."""
    xs = np.linspace(-50, 100, 31)
    c = np.stack([xs, np.zeros_like(xs)], 1)
    vmap = VectorMap({1: LaneSegment(1, c, c + [0, 1.75], c - [0, 1.75])}, [np.array([[-50, -4], [100, -4], [100, 4],
                                                                                        [-50, 4.0]])], [])
    T = 30
    pos = np.zeros((1, T, 2))
    pos[0, :, 0] = (np.arange(T) - 10) * 1.0
    tracks = Tracks(ids=["car"], object_type=[VEHICLE], position=pos, heading=np.zeros((1, T)),
                    valid=np.ones((1, T), bool), size=np.array([[4.5, 2.0]]), category=np.full(1, 2))
    return Scene("straight", "test", 0.1, vmap, tracks)


def _pixel(fig, xy):
    ax = fig.axes[0]
    u, v = ax.transData.transform(xy)
    h = fig.canvas.get_width_height()[1]
    return int(round(h - v)), int(round(u))


def test_scene_figure_draws_modes_by_probability_and_the_ground_truth_where_they_are():
    scene = _straight_scene()
    H = 19
    fut = scene.tracks.position[0, 11:11 + H]
    left = fut + [0.0, 12.0]      # a mode 12 m to the left (+y), likely
    right = fut + [0.0, -12.0]    # an unlikely one to the right
    pred = {"track_id": ["car"], "traj": np.stack([left, right])[None], "probs": np.array([[0.8, 0.2]])}
    fig = scene_figure(scene, 10, pred, margin_m=5.0)
    img = figure_rgb(fig)
    cmap = matplotlib.colormaps[PROB_CMAP]
    for xy, p in ((left[-1], 0.8), (right[-1], 0.2)):
        r, c = _pixel(fig, xy)
        want = np.array(cmap(p)[:3]) * 255
        assert np.abs(img[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3) - want).sum(1).min() < 30, (xy, p)
    r, c = _pixel(fig, fut[12])          # the ground truth, between the two modes
    assert (np.abs(img[r - 1:r + 2, c - 1:c + 2].reshape(-1, 3).astype(int) - [0, 176, 0]).sum(1) < 40).any()
    r, c = _pixel(fig, scene.tracks.position[0, 10])   # the predicted actor's box, dark blue
    assert np.abs(img[r, c].astype(int) - [31, 78, 156]).sum() < 40
    matplotlib.pyplot.close(fig)


def test_a_reused_canvas_draws_each_picture_as_a_figure_of_its_own(av2_dir):
    """SceneCanvas (the evaluation's world pictures) keeps one figure: every picture is pixel for pixel the
    scene_figure of the same scene, whatever was drawn before it (no artist left behind, the legend only where
    there is a ground truth)."""
    from mtp.data.sources.av2 import AV2Source

    src = AV2Source(av2_dir)
    straight = _straight_scene()
    real = src.load(src.scene_ids()[1])
    fut = straight.tracks.position[0, 11:30]
    pred = {"track_id": ["car"], "traj": np.stack([fut + [0, 3.0], fut])[None], "probs": np.array([[0.7, 0.3]])}
    k = int(np.flatnonzero(real.tracks.valid[:, 49])[0])
    p = real.tracks.position[k, 49]
    ahead = p + np.stack([np.linspace(1, 30, 30), np.zeros(30)], 1)
    far = {"track_id": [real.tracks.ids[k]], "traj": np.stack([ahead, ahead + [0, 5.0], ahead - [0, 5.0]])[None],
           "probs": np.array([[0.5, 0.3, 0.2]])}
    cases = [(straight, 10, pred), (real, 49, far), (straight, 29, pred), (straight, 10, pred)]   # t = 29: no truth
    canvas = SceneCanvas(size_in=3.8)
    try:
        drawn = [canvas.picture(scene, t, pr) for scene, t, pr in cases]
    finally:
        canvas.close()
    for (scene, t, pr), img in zip(cases, drawn):
        fig = scene_figure(scene, t, pr, size_in=3.8)
        assert np.array_equal(img, figure_rgb(fig)), (scene.id, t)
        matplotlib.pyplot.close(fig)
    assert not np.array_equal(drawn[0], drawn[2])


def test_prediction_picture_puts_the_most_likely_mode_on_top_in_its_colour():
    ctx = RenderContext(64, 1.0, (0.5, 0.75))
    raster = np.zeros((3, 64, 64), np.uint8)
    ahead = np.stack([np.linspace(1, 30, 30), np.zeros(30)], 1)     # both modes straight ahead, same place
    img = prediction_picture(raster, ctx, np.stack([ahead, ahead]), np.array([0.9, 0.1]), scale=2)
    assert img.shape == (128, 128, 3)
    col = img[2 * 48 - 40, 2 * 32 - 3:2 * 32 + 3]      # 20 m ahead: rows go up from the actor at row 48
    assert (np.abs(col.astype(int) - mode_colors([0.9])[0]).sum(1) < 10).any()


@pytest.mark.slow
def test_visualize_cli_on_av2_and_bad_input(tmp_path, av2_dir, tiny_ckpt):
    from mtp.data.sources.av2 import AV2Source

    sid = AV2Source(av2_dir).scene_ids()[0]
    out = tmp_path / "viz"
    common = [f"ckpt_path={tiny_ckpt}", "data=av2", f"data.root={av2_dir}", f"out={out}",
              f"paths.output_dir={tmp_path}"]
    r = cli("visualize.py", *common, f"scene={sid}")
    assert r.returncode == 0, r.stderr[-2000:]
    png = out / f"scene_{sid}_t49.png"
    img = cv2.imread(str(png))
    assert img is not None and img.shape[0] > 300 and img.shape[1] > 300
    assert not list(out.glob(".*tmp*"))                       # nothing half-written left
    r = cli("visualize.py", *common, f"scene={sid}")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1] == f"error: out: {png} exists; choose another " \
                                                                       "folder or pass overwrite=true"
    # The other bad inputs in-process (the refusal above is the command line's one-line check)
    from conftest import compose
    from mtp.run.visualize import visualize

    inproc = [o for o in common if not o.startswith("paths.output_dir=")] + [f"paths.run_dir={tmp_path / 'v'}"]
    for extra, match in ((["scene=nope"], r"has no scene 'nope' \(4 scenes in av2"),
                         ([], r"scene: give one with scene=<id>"),
                         ([f"scene={sid}", "overwrite=true", "actors=[nope]"], "has no track nope")):
        with user_error(match):
            visualize(compose("visualize", inproc + extra))


@pytest.mark.slow
def test_visualize_cli_gif_on_the_synthetic_world(tmp_path, tiny_ckpt):
    from PIL import Image

    from conftest import DEBUG, compose
    from mtp.run.builders import build_source

    sid = build_source(compose("precompute", DEBUG).data).scene_ids()[0]
    out = tmp_path / "viz"
    r = cli("visualize.py", f"ckpt_path={tiny_ckpt}", f"scene={sid}", "gif=true", "gif_stride=20", f"out={out}",
            f"paths.output_dir={tmp_path}")
    assert r.returncode == 0, r.stderr[-2000:]
    gif = Image.open(out / f"scene_{sid}.gif")
    assert gif.n_frames >= 3
    assert len(list(out.glob("scene_*_t*.png"))) == 1


@pytest.mark.parametrize("logger", ["tensorboard", "csv"])
def test_validation_pictures_reach_the_logger(tmp_path, shared_data_dir, logger):
    """logger=tensorboard works after the README's install (tensorboard is in the [test] extra); the
    grid of validation predictions is an image in its event file, or PNG files with the CSV logger."""
    from mtp.run.train import train

    run = tmp_path / "run"
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=4", "trainer.val_check_interval=2",
                    "trainer.limit_val_batches=1", f"logger={logger}", "callbacks.val_pictures.every_n_val=1",
                    "callbacks.val_pictures.num_images=3"))
    if logger == "csv":
        pngs = sorted((run / "val_pictures").glob("step*.png"))
        assert [p.name for p in pngs] == ["step0000002.png", "step0000004.png"]
        assert cv2.imread(str(pngs[0])).shape[1] > 3 * 64
    else:
        from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

        events = EventAccumulator(str(run / "tensorboard"), size_guidance={"images": 0})
        events.Reload()
        assert "val/predictions" in events.Tags()["images"]
        assert [e.step for e in events.Images("val/predictions")] == [2, 4]
        assert any(t.startswith("val/") for t in events.Tags()["scalars"])
