"""Per-sample records of one evaluation: the numbers of every sample (``samples.parquet`` beside
``metrics.json``) and, for a bounded set of them, the predictions to draw (the results page,
:mod:`mtp.evaluation.page`).

Per sample (metres, actor frame at t; the paper's selected mode, :func:`~mtp.metrics.trajectory.select_mode`):
``err_1s`` its displacement at 1 s (NaN for a horizon under 1 s), ``err_end`` at the last valid step,
``min_ade`` / ``min_fde`` the best over all modes (each mode on its own), ``p_top`` the largest mode
probability, ``p_best`` the probability of the min-FDE mode, ``cv_fde`` constant velocity's final error
(the difficulty slices' rollout), ``speed`` at t (m/s), ``maneuver`` (left / straight / right), ``group``
(the location or source the sample belongs to), ``modes`` (how many it has: fewer for lane following), and
its ids: ``index`` (in the split), ``scene_id``,
``track_id``, ``t``.
"""
from __future__ import annotations

import numpy as np
import torch

from mtp.data.scene import MANEUVER_NAMES
from mtp.geometry import constant_velocity, last_valid_index
from mtp.metrics.trajectory import select_mode

SPEED_BANDS = (3.0, 8.0, 13.0)    # m/s: walking pace, town, arterial, fast
NUMBERS = ("err_1s", "err_end", "min_ade", "min_fde", "p_top", "p_best", "cv_fde", "speed")


def speed_band(speed: np.ndarray) -> np.ndarray:
    """(N,) m/s -> (N,) band names (``<3 m/s``, ``3–8 m/s``, ``8–13 m/s``, ``≥13 m/s``)."""
    e = [f"{x:g}" for x in SPEED_BANDS]
    names = np.array([f"<{e[0]} m/s"] + [f"{a}–{b} m/s" for a, b in zip(e, e[1:])] + [f"≥{e[-1]} m/s"])
    return names[np.searchsorted(np.asarray(SPEED_BANDS), speed, side="right")]


class SampleRecords:
    """Collects :data:`NUMBERS` and the ids of every sample of an evaluation, batch by batch, and keeps
    every sample's predicted modes (float16) so that the pictures can be drawn once the worst and best
    are known. ``group_of``: scene id -> group name (None: ``default_group`` for all)."""

    def __init__(self, min_prob: float = 0.2, dt: float = 0.1, group_of=None, default_group: str = "all"):
        self.min_prob, self.dt, self.group_of, self.default_group = min_prob, dt, group_of, default_group
        self.cols: dict[str, list] = {k: [] for k in ("index", "scene_id", "track_id", "t", "maneuver", "group",
                                                      "modes", *NUMBERS)}
        self.traj: list[np.ndarray] = []
        self.probs: list[np.ndarray] = []

    def update(self, batch: dict, pred: dict) -> None:
        traj, future = pred["traj"].float(), batch["future"].float()
        mask = batch["future_valid"].bool()
        B, M, H, _ = traj.shape
        probs = pred["logits"].float().softmax(dim=1)
        b = torch.arange(B, device=traj.device)
        last = last_valid_index(mask)
        dist = torch.linalg.vector_norm(traj - future[:, None], dim=-1)                     # (B, M, H)
        m = mask[:, None].to(dist.dtype)
        ade = (dist * m).sum(-1) / m.sum(-1).clamp(min=1.0)             # as geometry.ade_per_mode, from dist
        fde = dist[b, :, last]                                                              # (B, M)
        if pred.get("mode_valid") is not None:          # lane following: modes that do not exist never match
            gone = ~pred["mode_valid"].bool()
            ade, fde = ade.masked_fill(gone, float("inf")), fde.masked_fill(gone, float("inf"))
        chosen, _ = select_mode(probs, ade, self.min_prob)
        best = fde.argmin(dim=1)
        times = torch.arange(1, H + 1, device=traj.device, dtype=torch.float32) * self.dt
        cv = constant_velocity(batch["state"][:, 0].float(), times)
        modes = (pred["mode_valid"].bool().sum(dim=1) if pred.get("mode_valid") is not None
                 else torch.full((B,), M, device=traj.device))
        self.cols["modes"].append(modes.cpu().numpy().astype(np.int16))
        values = {
            "err_1s": dist[b, chosen, 9] if H > 9 else torch.full((B,), float("nan")),
            "err_end": dist[b, chosen, last], "min_ade": ade.min(dim=1).values, "min_fde": fde.min(dim=1).values,
            "p_top": probs.max(dim=1).values, "p_best": probs[b, best],
            "cv_fde": torch.linalg.vector_norm(cv[b, last] - future[b, last], dim=-1),
            "speed": batch["state"][:, 0].float()}
        for k, v in values.items():
            self.cols[k].append(v.cpu().numpy().astype(np.float32))
        self.cols["index"].append(batch["index"].cpu().numpy().astype(np.int64))
        self.cols["t"].append(batch["t"].cpu().numpy().astype(np.int32))
        self.cols["maneuver"].append(np.asarray(MANEUVER_NAMES)[batch["maneuver"].cpu().numpy().astype(int)])
        sids = list(batch["scene_id"])
        self.cols["scene_id"].append(np.asarray(sids, dtype=object))
        self.cols["track_id"].append(np.asarray(list(batch["track_id"]), dtype=object))
        groups = [self.group_of(s) for s in sids] if self.group_of else [self.default_group] * len(sids)
        self.cols["group"].append(np.asarray(groups, dtype=object))
        self.traj.append(traj.cpu().numpy().astype(np.float16))
        self.probs.append(probs.cpu().numpy().astype(np.float32))

    def __len__(self) -> int:
        return int(sum(len(x) for x in self.cols["index"]))

    def table(self) -> dict[str, np.ndarray]:
        """Every column over every sample so far (plus ``speed_band``)."""
        out = {k: (np.concatenate(v) if v else np.zeros(0)) for k, v in self.cols.items()}
        out["speed_band"] = speed_band(out["speed"]) if len(out["speed"]) else np.zeros(0, dtype=object)
        return out

    def predictions(self) -> tuple[np.ndarray, np.ndarray]:
        """(N, M, H, 2) float16 modes and (N, M) probabilities, in record order."""
        return np.concatenate(self.traj), np.concatenate(self.probs)


def write_parquet(table: dict[str, np.ndarray], path) -> None:
    """The records as ``samples.parquet`` (one row per sample), written whole or not at all."""
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    from mtp.data.store import atomic_write_bytes

    cols = {k: pa.array(v.tolist() if v.dtype == object else v) for k, v in table.items()}
    buf = io.BytesIO()
    pq.write_table(pa.table(cols), buf)
    atomic_write_bytes(path, [buf.getvalue()])


def read_parquet(path) -> dict[str, np.ndarray]:
    """``samples.parquet`` back as columns (strings as object arrays)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = pq.read_table(path)
    return {name: (np.asarray(t.column(name).to_pylist(), dtype=object) if pa.types.is_string(t.schema.field(name).type)
                   else t.column(name).to_numpy()) for name in t.column_names}


def draw_pictures(table: dict[str, np.ndarray], traj: np.ndarray, probs: np.ndarray, dataset, ctx,
                  chosen: dict[int, list[str]], dt: float = 0.1) -> dict[int, bytes]:
    """PNG bytes of every chosen record position: the raster the model saw (from ``dataset``, by the
    sample's split index), its modes coloured by probability, the truth (green) and constant velocity
    (white), 2x upscaled."""
    import cv2

    from mtp.data.raster import RenderContext
    from mtp.evaluation.pictures import draw_trajectory, prediction_picture

    big = RenderContext(ctx.size * 2, ctx.resolution / 2, (ctx.u0 / ctx.size, ctx.v0 / ctx.size))   # the 2x picture
    out = {}
    for r in sorted(chosen):
        sample = dataset[int(table["index"][r])]
        raster = sample["raster"].numpy() if hasattr(sample["raster"], "numpy") else np.asarray(sample["raster"])
        future = np.asarray(sample["future"], float)
        valid = np.asarray(sample["future_valid"], bool)
        img = prediction_picture(raster, ctx, traj[r].astype(np.float32), probs[r], future, valid)
        steps = np.arange(1, future.shape[0] + 1) * dt
        cv = np.stack([float(np.asarray(sample["state"])[0]) * steps, np.zeros_like(steps)], axis=1)
        draw_trajectory(img, big, cv, (255, 255, 255), thickness=1)
        ok, buf = cv2.imencode(".png", img[..., ::-1])
        if ok:
            out[r] = buf.tobytes()
    return out


def picture_set(table: dict[str, np.ndarray], per_slice: int = 3, seed: int = 0,
                slices=("group", "maneuver", "speed_band")) -> dict[int, list[str]]:
    """The bounded set of samples to draw: for every slice value of ``slices``, the ``per_slice`` worst and
    best by ``err_end`` and ``per_slice`` drawn at random (seeded); record position -> why it is drawn."""
    rng = np.random.default_rng(seed)
    err = np.nan_to_num(table["err_end"].astype(float), nan=-1.0)
    chosen: dict[int, list[str]] = {}
    for key in slices:
        for value in sorted(set(table[key].tolist())):
            rows = np.flatnonzero(table[key] == value)
            order = rows[np.argsort(err[rows], kind="stable")]
            picks = [(order[::-1][:per_slice], "worst"), (order[:per_slice], "best"),
                     (rng.choice(rows, size=min(per_slice, len(rows)), replace=False), "random")]
            for rs, why in picks:
                for r in rs.tolist():
                    chosen.setdefault(int(r), []).append(f"{why} of {key} {value}")
    return chosen


def world_pictures(table: dict, traj: np.ndarray, probs: np.ndarray, dataset, rows, load_scene) -> dict[int, bytes]:
    """JPEG bytes of each record position in ``rows``: its scene in the world frame at t (map, every actor,
    the modes by probability, the truth; :func:`mtp.evaluation.pictures.scene_figure`), the scene read by
    ``load_scene(scene_id)``. A scene that cannot be read gives no picture (the page says so)."""
    import cv2

    from mtp.evaluation.pictures import SceneCanvas
    from mtp.geometry import actor_from_world, transform_points

    out = {}
    scenes: dict = {}
    canvas = SceneCanvas(size_in=3.8)
    try:
        for r in sorted(rows, key=lambda r: (str(table["scene_id"][r]), int(r))):    # each scene read once
            sample = dataset[int(table["index"][r])]
            pose = np.asarray(sample["actor_pose"], float)
            world = np.linalg.inv(actor_from_world(pose[:2], float(pose[2])))
            modes = np.stack([transform_points(world, m.astype(np.float64)) for m in traj[r]])
            sid = str(table["scene_id"][r])
            if sid not in scenes:
                scenes.clear()
                try:
                    scenes[sid] = load_scene(sid)
                except Exception:          # noqa: BLE001 - a picture is not worth failing an evaluation for
                    scenes[sid] = None
            if scenes[sid] is None:
                continue
            rgb = canvas.picture(scenes[sid], int(table["t"][r]), {"track_id": [str(table["track_id"][r])],
                                                                   "traj": modes[None], "probs": probs[r][None]})
            ok, buf = cv2.imencode(".jpg", rgb[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, 85])
            if ok:
                out[r] = buf.tobytes()
    finally:
        canvas.close()
    return out


def write_records(records: SampleRecords, dataset, raster: dict, out_dir, per_slice: int = 3, seed: int = 0,
                  load_scene=None) -> dict:
    """``samples.parquet`` and the drawn set (``pictures/<index>.png``, with ``load_scene`` (scene id ->
    :class:`~mtp.data.scene.Scene`) also ``pictures/<index>_world.jpg``; ``pictures/drawn.json``: why each
    is drawn) of one evaluation into ``out_dir``; returns what ``metrics.json`` says of them."""
    import json
    from pathlib import Path

    from mtp.data.raster import RenderContext
    from mtp.data.store import atomic_write_bytes, atomic_write_text

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    table = records.table()
    write_parquet(table, out_dir / "samples.parquet")
    chosen = picture_set(table, per_slice, seed)
    traj, probs = records.predictions()
    dataset = getattr(dataset, "base", dataset)    # lane following: the shards' plain rasters under the candidates
    ctx = RenderContext(int(raster["size"]), float(raster["resolution"]), tuple(raster["actor_position"]))
    pngs = draw_pictures(table, traj, probs, dataset, ctx, chosen, records.dt)
    (out_dir / "pictures").mkdir(parents=True, exist_ok=True)
    for r, png in pngs.items():
        atomic_write_bytes(out_dir / "pictures" / f"{int(table['index'][r])}.png", [png])
    worlds = world_pictures(table, traj, probs, dataset, sorted(pngs), load_scene) if load_scene else {}
    for r, png in worlds.items():
        atomic_write_bytes(out_dir / "pictures" / f"{int(table['index'][r])}_world.jpg", [png])
    atomic_write_text(out_dir / "pictures" / "drawn.json",
                      json.dumps({str(int(table["index"][r])): chosen[r] for r in pngs}, indent=0))
    return {"samples_file": "samples.parquet", "pictures": len(pngs), "world_pictures": len(worlds), "pictures_rule":
            f"per group, maneuver and speed band: the {per_slice} worst and best by the error at the end and "
            f"{per_slice} at random (seed {seed})"}
