"""Predictions from a trained checkpoint for any scene, whether or not its future exists.

- :class:`Predictor` (Python API): ``Predictor.from_checkpoint(path).predict(scene, actors=None,
  t=None)`` gives world-frame trajectories (N, M, H, 2) in metres, probabilities (N, M) and the ids.
  A lane-following checkpoint is the same interface (one mode per candidate lane, the fallback's
  modes for actors without one).
- :func:`predict` (``src/predict.py``): every request of a data config's split, rendered on the fly
  in DataLoader workers (no precompute), batched, written as ``predictions.parquet`` (world frame)
  and, with ``format=av2``, the Argoverse 2 Motion Forecasting submission file; with ``format=interpret``
  INTERACTION's benchmark submission (:mod:`mtp.run.interpret`) for exactly the cases evaluation scores.

World frame: ``world = pose_xy + R(heading) @ actor_xy``, with the actor's pose at t.
"""
from __future__ import annotations

import logging
import time
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, open_dict

from mtp.data.lanes import LaneConfig
from mtp.data.precompute import SPLITS, assign_splits
from mtp.data.scene import OBJECT_TYPES
from mtp.data.requests import PredictionRequests, collate_requests, render_requests, request_fields, requests
from mtp.data.store import atomic_write_bytes, atomic_write_json, refuse_to_replace
from mtp.evaluation.loop import device_for, forward_batches
from mtp.hardware import eval_batch_size
from mtp.models.fusion import fold_batch_norm_
from mtp.run.interpret import check_submission, submission_tables, write_submission
from mtp.run.builders import build_lane_following, build_source, model_from_checkpoint, set_mode_temperature
from mtp.run.checkpoint_data import checkpoint_run
from mtp.run.checkpoints import load_checkpoint
from mtp.run.configs import dataset_spec

log = logging.getLogger(__name__)
AV2_MODES, AV2_STEPS = 6, 60


def to_world(traj: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(N, M, H, 2) actor-frame positions and (N, 3) world poses (x, y, heading) -> world frame."""
    c, s = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    x, y = traj[..., 0], traj[..., 1]
    return np.stack([pose[:, 0, None, None] + c[:, None, None] * x - s[:, None, None] * y,
                     pose[:, 1, None, None] + s[:, None, None] * x + c[:, None, None] * y], axis=-1)


class Predictor:
    """A checkpoint ready to predict (see the module docstring). ``device``: auto | cpu | cuda."""

    def __init__(self, model: torch.nn.Module, run: DictConfig, device="auto", precision: str = "auto",
                 channels_last: bool = True, lanes: LaneConfig | None = None):
        spec = dataset_spec(run)
        fold_batch_norm_(model)                # for good (a predictor only predicts): the same function, faster
        self.model, self.run, self.samples, self.raster, self.lanes = model, run, spec.samples, spec.raster, lanes
        self.device = device_for(str(device)) if not isinstance(device, torch.device) else device
        self.precision, self.channels_last = precision, channels_last
        self.horizon = int(run.horizon)
        self.progress = False   # a progress bar over batches (src/predict.py turns it on)

    @classmethod
    def from_checkpoint(cls, path, device="auto", trusted=(), lane_fallback: str = "cv", precision: str = "auto",
                        run: DictConfig | None = None, mode_temperature: float | None = None) -> "Predictor":
        """Load ``path`` (read as data, its config allow-listed: :mod:`mtp.run.checkpoints`).
        ``lane_fallback`` (lane-following checkpoints): cv | ukf | an MTP checkpoint. ``run``: the
        checkpoint's config with another data config (:func:`mtp.run.checkpoint_data.checkpoint_run`).
        ``mode_temperature``: T > 0 divides the mode logits (None: the checkpoint's, ``model.mode_temperature``)."""
        ckpt, saved = load_checkpoint(path, trusted)
        model = set_mode_temperature(model_from_checkpoint(ckpt, saved, str(path)), mode_temperature)
        run = run if run is not None else saved
        lanes = None
        if saved.raster.get("followed_lane", "none") != "none":
            model, lanes, _ = build_lane_following(model, saved, run.copy(), lane_fallback, trusted)
        return cls(model, run, device, precision, lanes=lanes)

    @property
    def modes(self) -> int:
        return int(self.model.modes)

    def predict_batches(self, batches):
        """(world traj (N, M, H, 2), probs (N, M), ids) over ``batches`` of request samples."""
        trajs, probs, meta = [], [], {"scene_id": [], "track_id": [], "t": [], "focal": []}
        for batch, pred in forward_batches(self.model, batches, self.device, self.precision, self.channels_last,
                                           progress=self.progress, desc="predict", fold_batch_norm=False):
            p = pred["logits"].float().softmax(dim=-1).cpu().numpy().astype(np.float64)
            trajs.append(to_world(pred["traj"].float().cpu().numpy().astype(np.float64),
                                  batch["actor_pose"].cpu().numpy()))
            probs.append(p)
            for key in meta:
                v = batch[key]
                meta[key] += v if isinstance(v, list) else v.cpu().tolist()
        if not trajs:
            return np.zeros((0, self.modes, self.horizon, 2)), np.zeros((0, self.modes)), meta
        return np.concatenate(trajs), np.concatenate(probs), meta

    def predict(self, scene, actors=None, t: int | None = None, min_history: int = 1, batch_size: int = 64,
                strict: bool | None = None) -> dict:
        """Predict ``actors`` (track ids; None: those ``data.samples.actors`` selects) of ``scene`` at
        step ``t`` (None: the scene's "now", else every ``data.samples.stride`` steps). ``strict``:
        a named actor or step that cannot be predicted is an error (default when either is given);
        with ``strict=False`` it is skipped.

        Returns ``traj`` (N, M, H, 2) float64 world frame (m), ``probs`` (N, M) (rows sum to 1),
        ``track_id`` (N,), ``t`` (N,) steps, ``scene_id``."""
        rows, steps = requests(scene, self.samples, actors, t, min_history, strict)
        samples = list(render_requests(scene, request_fields(scene, rows, steps, self.samples), self.raster,
                                       self.lanes))
        batches = [collate_requests(samples[i:i + batch_size]) for i in range(0, len(samples), batch_size)]
        traj, probs, meta = self.predict_batches(batches)
        return {"scene_id": scene.id, "track_id": meta["track_id"], "t": np.array(meta["t"], np.int64),
                "traj": traj, "probs": probs}


# --- src/predict.py --------------------------------------------------------------------------------

def _scenes(source, run: DictConfig, split: str) -> list[str]:
    """The scene ids of ``split`` (``all``: every one), split as precompute splits them."""
    spec = dataset_spec(run)
    ids = source.scene_ids()
    ids = list(ids[:spec.max_scenes] if spec.max_scenes else ids)
    if split == "all":
        return ids
    if split not in SPLITS:
        raise ValueError(f"split must be one of {', '.join(SPLITS)} or all, got '{split}'")
    official = {s: source.official_split(s) for s in ids} if spec.split.get("official") else None
    splits = assign_splits(ids, spec.split.get("ratios", (3, 1, 1)), spec.split.get("seed", 0), official)
    return [s for s in ids if splits[s] == split]


def _atomic_parquet(table, path: Path) -> None:
    """A pyarrow table as a Parquet file, written whole or not at all (:func:`atomic_write_bytes`)."""
    import io

    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(table, buf)
    atomic_write_bytes(path, [buf.getvalue()])


def prediction_table(traj: np.ndarray, probs: np.ndarray, meta: dict, dt: float):
    """One row per (scene, track, t, mode): probability and the H world-frame x, y (m)."""
    import pyarrow as pa

    N, M, H, _ = traj.shape
    rep = lambda v: np.repeat(np.asarray(v), M)  # noqa: E731
    return pa.table({
        "scene_id": pa.array(rep(meta["scene_id"]).astype(str)),
        "track_id": pa.array(rep(meta["track_id"]).astype(str)),
        "t": pa.array(rep(meta["t"]).astype(np.int32)), "timestamp_s": pa.array(rep(meta["t"]).astype(np.float64) * dt),
        "mode": pa.array(np.tile(np.arange(M, dtype=np.int16), N)), "probability": pa.array(probs.reshape(-1)),
        "x": pa.array(list(traj[..., 0].reshape(N * M, H))), "y": pa.array(list(traj[..., 1].reshape(N * M, H)))})


def av2_submission(traj: np.ndarray, probs: np.ndarray, meta: dict):
    """The AV2 Motion Forecasting challenge table (av2-api ``ChallengeSubmission``): per scenario
    its focal track's K ≤ 6 most probable trajectories of 60 steps, probabilities renormalised to
    sum to 1; columns scenario_id, track_id, probability, predicted_trajectory_x, _y."""
    import pyarrow as pa

    if traj.shape[2] != AV2_STEPS:
        raise ValueError(f"format=av2: the AV2 challenge scores {AV2_STEPS} future steps; this model predicts "
                         f"{traj.shape[2]}")
    focal = np.flatnonzero(np.asarray(meta["focal"], bool))
    scenes = sorted(set(meta["scene_id"]))
    if len({meta["scene_id"][i] for i in focal}) != len(scenes):
        missing = sorted(set(scenes) - {meta["scene_id"][i] for i in focal})
        raise ValueError(f"format=av2: {len(missing)} scenarios have no focal-track prediction (e.g. {missing[0]}); "
                         f"predict with actors=focal or scored at the last observed step")
    rows = {"scenario_id": [], "track_id": [], "probability": [], "predicted_trajectory_x": [],
            "predicted_trajectory_y": []}
    for i in focal:
        k = min(AV2_MODES, probs.shape[1])
        top = np.argsort(-probs[i], kind="stable")[:k]
        p = probs[i, top] / probs[i, top].sum()
        for j, m in enumerate(top):
            rows["scenario_id"].append(meta["scene_id"][i])
            rows["track_id"].append(meta["track_id"][i])
            rows["probability"].append(float(p[j]))
            rows["predicted_trajectory_x"].append(traj[i, m, :, 0])
            rows["predicted_trajectory_y"].append(traj[i, m, :, 1])
    return pa.table({k: pa.array(v) for k, v in rows.items()})


def _check_focal(source, scenes: list[str], fmt: str) -> None:
    """A focal-track request (``format=av2``, ``actors=focal``) on a source whose scenes mark no focal
    track (WOMD and ScenarioNet have none: only Argoverse 2 names one) is refused with that reason
    (the first scene is read to tell)."""
    scene = source.load(scenes[0])
    if scene.focal_track is None:
        what = "format=av2 predicts each scenario's focal track" if fmt == "av2" else "actors=focal"
        raise ValueError(f"{what}, but the scenes of this source ({scene.source}, e.g. {scene.id}) mark no focal "
                         f"track (only Argoverse 2 scenarios do); use format=parquet with actors=scored or actors=all")


def predict(cfg: DictConfig) -> dict:
    """``src/predict.py``: the predictions of ``ckpt_path`` for ``split`` of ``data`` (default: the
    checkpoint's), into ``out`` (``predictions.parquet``, ``predict.json`` and, with ``format=av2``,
    ``submission_av2.parquet``; with ``format=interpret``, ``<LOCATION>_sub.csv`` and
    ``submission_interpret.zip``)."""
    if cfg.format not in ("parquet", "av2", "interpret"):
        raise ValueError(f"format must be parquet, av2 or interpret, got '{cfg.format}'")
    out = Path(cfg.out)
    target = out / "predictions.parquet"
    if out.exists() and not out.is_dir():
        raise FileExistsError(f"out: {out} is a file; predict writes a folder there: choose another out")
    extra = {"av2": [out / "submission_av2.parquet"],
             "interpret": [out / "submission_interpret.zip"] + (sorted(out.glob("*_sub.csv")) if out.is_dir() else [])}
    refuse_to_replace([target, out / "predict.json"] + extra.get(str(cfg.format), []), bool(cfg.overwrite), "out")
    trusted = cfg.get("trusted_targets") or ()
    _, saved = load_checkpoint(cfg.ckpt_path, trusted)
    run = checkpoint_run(saved, cfg, cfg.get("data"), reads_scenes=True)
    actors = cfg.get("actors")
    if cfg.format == "interpret" and (actors is not None or cfg.get("t") is not None):
        raise ValueError("format=interpret predicts the benchmark's cases (every sample evaluation scores); leave "
                         "actors and t unset")
    if cfg.format == "av2" and actors is None:
        actors = "focal"                 # the challenge scores the focal track, whatever its type
    if isinstance(actors, str):          # focal | scored | all: a selection rule, not ids
        with open_dict(run):
            run.data.samples.actors = actors
            if cfg.format == "av2":
                run.data.samples.actor_types = list(OBJECT_TYPES)
        actors = None
    predictor = Predictor.from_checkpoint(cfg.ckpt_path, cfg.evaluation.accelerator, trusted,
                                          cfg.evaluation.lane_fallback, cfg.evaluation.precision, run=run,
                                          mode_temperature=cfg.get("mode_temperature"))
    predictor.progress = bool(cfg.evaluation.progress)
    source = build_source(run.data, trusted)
    if cfg.format == "interpret":
        check_submission(predictor.horizon, source)
    scenes = _scenes(source, run, str(cfg.split))
    if not scenes:
        raise ValueError(f"split={cfg.split}: the data config {run.data.name} has no scenes in it")
    if cfg.format == "av2" or run.data.samples.actors == "focal":
        _check_focal(source, scenes, str(cfg.format))
    dataset = PredictionRequests(source, scenes, predictor.samples, predictor.raster, predictor.lanes,
                                 actors=list(actors) if actors is not None else None, t=cfg.get("t"),
                                 min_history=int(cfg.min_history_steps), as_samples=cfg.format == "interpret")
    batch = (eval_batch_size(cfg.evaluation.batch_size, predictor.device)
             // (predictor.lanes.max_candidates if predictor.lanes else 1))
    workers = min(int(cfg.evaluation.num_workers), len(scenes))
    loader = torch.utils.data.DataLoader(dataset, batch_size=max(batch, 1), num_workers=workers,
                                         collate_fn=collate_requests)
    start = time.perf_counter()
    traj, probs, meta = predictor.predict_batches(loader)
    seconds = time.perf_counter() - start
    if not len(traj):
        raise ValueError(f"split={cfg.split}: no actor of the {len(scenes)} scenes could be predicted (none valid "
                         f"with min_history_steps={cfg.min_history_steps} at the requested steps)")
    order = np.lexsort((np.asarray(meta["t"]), np.asarray(meta["track_id"]), np.asarray(meta["scene_id"])))
    traj, probs = traj[order], probs[order]
    meta = {k: [v[i] for i in order] for k, v in meta.items()}
    out.mkdir(parents=True, exist_ok=True)
    _atomic_parquet(prediction_table(traj, probs, meta, float(source.dt)), target)
    files = [str(target)]
    if cfg.format == "av2":
        _atomic_parquet(av2_submission(traj, probs, meta), out / "submission_av2.parquet")
        files.append(str(out / "submission_av2.parquet"))
    if cfg.format == "interpret":
        files += [str(p) for p in write_submission(submission_tables(traj, probs, meta, source), out)]
    summary = {"checkpoint": str(Path(cfg.ckpt_path).resolve()), "data": str(run.data.name), "split": str(cfg.split),
               "scenes": len(scenes), "predictions": int(len(traj)), "modes": int(traj.shape[1]),
               "horizon": int(traj.shape[2]), "seconds": round(seconds, 2),
               "predictions_per_second": round(len(traj) / max(seconds, 1e-9), 1), "files": files,
               "frame": "world (the source's coordinates, metres)"}
    atomic_write_json(out / "predict.json", summary)
    log.info("%d predictions of %d scenes in %.1f s -> %s", len(traj), len(scenes), seconds, ", ".join(files))
    return summary
