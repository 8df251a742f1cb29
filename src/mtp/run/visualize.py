"""``src/visualize.py``: look at a checkpoint's predictions on one scene, in the world frame.

    python src/visualize.py ckpt_path=<ckpt> [data=av2 data.root=<dir>] scene=<id> [t=<step>] [gif=true]

Draws the scene's map, every actor at step ``t`` and every predicted actor's modes coloured by
probability, with the ground truth where the scene has one (:func:`mtp.evaluation.pictures.scene_figure`),
to ``<out>/scene_<id>_t<t>.png``; with ``gif=true`` also ``<out>/scene_<id>.gif``, one frame every
``gif_stride`` steps over the scene's timeline (the view fixed to the whole animation's extent).
Rasters are rendered on the fly, as ``predict.py`` renders them (:class:`mtp.run.predict.Predictor`).
"""
from __future__ import annotations

import logging
from pathlib import Path

import matplotlib.pyplot as plt
from omegaconf import DictConfig

from mtp.evaluation.pictures import SceneCanvas, figure_rgb, scene_extent, scene_figure, write_gif, write_png
from mtp.run.builders import build_source
from mtp.run.checkpoint_data import checkpoint_run
from mtp.run.checkpoints import load_checkpoint
from mtp.run.predict import Predictor

log = logging.getLogger(__name__)


def default_step(scene, predictor: Predictor) -> int:
    """The scene's "now" where the source has one (AV2: 49), else the latest step that leaves the
    model's whole horizon of ground truth after it (or the middle step of a shorter scene)."""
    if scene.current_step is not None:
        return int(scene.current_step)
    T = scene.tracks.num_steps
    t = T - 1 - predictor.horizon
    return int(t) if t >= predictor.samples.history_steps else T // 2


def visualize(cfg: DictConfig) -> dict:
    out = Path(cfg.out)
    trusted = cfg.get("trusted_targets") or ()
    _, saved = load_checkpoint(cfg.ckpt_path, trusted)
    run = checkpoint_run(saved, cfg, cfg.get("data"), reads_scenes=True)
    source = build_source(run.data, trusted)
    ids = source.scene_ids()
    sid = None if cfg.get("scene") is None else str(cfg.scene)
    if sid not in ids:
        what = "give one with scene=<id>" if sid is None else f"{run.data.name} has no scene '{sid}'"
        raise ValueError(f"scene: {what} ({len(ids)} scenes in {run.data.name}, e.g. {', '.join(ids[:3])})")
    png = out / f"scene_{sid}_t{{t}}.png"
    gif = out / f"scene_{sid}.gif"
    predictor = Predictor.from_checkpoint(cfg.ckpt_path, cfg.evaluation.accelerator, trusted,
                                          cfg.evaluation.lane_fallback, cfg.evaluation.precision, run=run)
    scene = source.load(sid)
    t = int(cfg.t) if cfg.get("t") is not None else default_step(scene, predictor)
    png = Path(str(png).format(t=t))
    targets = [png] + ([gif] if cfg.gif else [])
    for target in targets:
        if target.exists() and not cfg.overwrite:
            raise FileExistsError(f"out: {target} exists; choose another folder or pass overwrite=true")
    actors = list(cfg.actors) if cfg.get("actors") is not None else None
    label = str(saved.get("label", "")) or Path(cfg.ckpt_path).stem
    pred = predictor.predict(scene, actors, t, min_history=int(cfg.min_history_steps), strict=actors is not None)
    out.mkdir(parents=True, exist_ok=True)
    fig = scene_figure(scene, t, pred, title=f"{scene.source} {sid}  t = {t} ({t * scene.dt:.1f} s)  {label}")
    write_png(png, figure_rgb(fig))
    plt.close(fig)
    files = [str(png)]
    if cfg.gif:
        stride = int(cfg.gif_stride)
        if stride < 1:
            raise ValueError(f"gif_stride must be >= 1, got {stride}")
        steps = range(predictor.samples.history_steps if scene.current_step is None else 0,
                      scene.tracks.num_steps, stride)
        frames = [(k, predictor.predict(scene, actors, k, min_history=int(cfg.min_history_steps), strict=False))
                  for k in steps]
        frames = [(k, p) for k, p in frames if len(p["traj"])]
        if not frames:
            raise ValueError(f"gif: no step of scene {sid} has an actor to predict")
        extent = scene_extent(scene, frames[0][0], [p for _, p in frames])
        canvas = SceneCanvas()                   # one figure for every frame
        try:
            images = [canvas.picture(scene, k, p, title=f"{scene.source} {sid}  t = {k} ({k * scene.dt:.1f} s)  "
                                                        f"{label}", extent=extent) for k, p in frames]
        finally:
            canvas.close()
        write_gif(gif, images, fps=float(cfg.gif_fps))
        files.append(str(gif))
    log.info("%d actors predicted at t=%d -> %s", len(pred["traj"]), t, ", ".join(files))
    return {"scene": sid, "t": t, "actors": len(pred["traj"]), "files": files}
