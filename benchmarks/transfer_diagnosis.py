"""Where a checkpoint's selected mode departs from constant velocity on the real samples (issue 25):
per source, over the samples with a full 6-s future, the mean final error of the model and of CV,
and a least-squares fit of the selected mode's along-track offset from the CV rollout at 6 s,

    offset = slope · a · t² / 2 + intercept       (a: the acceleration at t in the state, t = 6 s)

— *slope* is how much of the acceleration the head extrapolates (1: as if it lasted 6 s), *intercept*
how much slower (negative) than CV it predicts an actor at a = 0 — beside the same fit of the truth
(what the source itself would have taught), then the samples where the model loses most against CV.
The selected mode is the one ``eval.py`` scores (the paper's rule, ``metrics.metrics.trajectory.min_prob``:
the lowest-ADE mode among those at least that probable, else the most probable).

    python benchmarks/transfer_diagnosis.py outputs/real_transfer/preset-seed0/checkpoints/<best>.ckpt \
        [--sources av2,waymo,scenarionet] [--data ../shared/data] [--worst 8] [--out results.json]

(``<best>``: the run's ``train_metrics.json`` ``best_checkpoint``, the one ``real_transfer.py`` scores;
``last.ckpt`` is the run's final state.)
"""
import argparse
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

from mtp.data.store import atomic_write_text  # noqa: E402
from mtp.evaluation.loop import forward_batches  # noqa: E402
from mtp.hardware import describe_cpu  # noqa: E402
from mtp.geometry import ade_per_mode  # noqa: E402
from mtp.metrics.trajectory import select_mode  # noqa: E402
from mtp.run.builders import checkpoint_run, model_from_checkpoint  # noqa: E402
from mtp.run.checkpoints import load_checkpoint  # noqa: E402
from mtp.run.evaluate import _datamodule  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from cross_dataset import SOURCES as ROOTS  # noqa: E402

ROOT_OF = dict(ROOTS.values())  # data config -> its root under the sample data folder


def fit(accel_term: np.ndarray, offset: np.ndarray) -> tuple[float, float]:
    """(slope, intercept) of the least-squares line ``offset = slope · accel_term + intercept``."""
    if len(offset) < 2 or np.ptp(accel_term) == 0:
        return float("nan"), float(offset.mean()) if len(offset) else float("nan")
    slope, intercept = np.polyfit(accel_term, offset, 1)
    return float(slope), float(intercept)


def diagnose(rows: np.ndarray) -> dict:
    """``rows`` (N, 8): speed, accel, heading rate, true end x, y, selected-mode end x, y, horizon (s)."""
    speed, accel, _, tx, ty, mx, my, t = rows.T
    cv_x = speed * t
    term = 0.5 * accel * t ** 2
    model_err, cv_err = np.hypot(mx - tx, my - ty), np.hypot(cv_x - tx, ty)
    return {"samples": int(len(rows)), "model_fde": float(model_err.mean()), "cv_fde": float(cv_err.mean()),
            "model": dict(zip(("slope", "intercept"), fit(term, mx - cv_x))),
            "truth": dict(zip(("slope", "intercept"), fit(term, tx - cv_x))),
            "loss_vs_cv": (model_err - cv_err).tolist()}


def rows_of(ckpt_path: str, source: str, data_root: Path) -> np.ndarray:
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("eval", overrides=[f"ckpt_path={ckpt_path}", f"data={source}",
                                         f"data.root={data_root / ROOT_OF[source]}", "split=all",
                                         f"paths.run_dir={ROOT / 'outputs' / 'transfer_diagnosis'}"])
    ckpt, saved = load_checkpoint(ckpt_path, cfg.get("trusted_targets") or ())
    model = model_from_checkpoint(ckpt, saved)
    datamodule = _datamodule(checkpoint_run(saved, cfg, cfg.data), cfg.evaluation, True)
    out = []
    for batch, pred in forward_batches(model, datamodule.loader("all"), torch.device("cpu"), progress=False):
        full = batch["future_valid"].bool().all(1)
        traj = pred["traj"].float()
        chosen, _ = select_mode(pred["logits"].float().softmax(1), ade_per_mode(traj, batch["future"].float(),
                                batch["future_valid"].bool()), float(cfg.metrics.metrics.trajectory.min_prob))
        sel = traj[torch.arange(len(full)), chosen, -1]                                  # (B, 2) at the end
        horizon = batch["future"].shape[1] * 0.1
        for i in torch.nonzero(full).flatten().tolist():
            out.append([*batch["state"][i].tolist(), *batch["future"][i, -1].tolist(), *sel[i].tolist(), horizon])
    return np.array(out, dtype=np.float64).reshape(-1, 8)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("ckpt")
    p.add_argument("--sources", default=",".join(ROOT_OF))
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    p.add_argument("--worst", type=int, default=5, help="samples listed per source, largest loss against CV first")
    p.add_argument("--out", default=None, help="also write the numbers as JSON here")
    a = p.parse_args()
    if not Path(a.ckpt).is_file():
        sys.exit(f"{a.ckpt}: no such checkpoint")
    unknown = [s for s in a.sources.split(",") if s not in ROOT_OF]
    if unknown:
        sys.exit(f"--sources: {', '.join(unknown)} unknown (one of {', '.join(ROOT_OF)})")
    results, lines = {}, [f"`{a.ckpt}` ({describe_cpu()}): selected mode's along-track offset from CV at the end, "
                          "fitted as slope · a·t²/2 + intercept (m)", "",
                          "| source | samples | model FDE | CV FDE | model slope / intercept | truth slope / intercept |",
                          "|---|---:|---:|---:|---|---|"]
    worst = []
    for source in a.sources.split(","):
        rows = rows_of(a.ckpt, source, Path(a.data))
        if not len(rows):
            lines.append(f"| {source} | 0 | – | – | – | – |")
            continue
        d = results[source] = diagnose(rows)
        lines.append(f"| {source} | {d['samples']} | {d['model_fde']:.2f} | {d['cv_fde']:.2f} | "
                     f"{d['model']['slope']:.2f} / {d['model']['intercept']:+.2f} | "
                     f"{d['truth']['slope']:.2f} / {d['truth']['intercept']:+.2f} |")
        for i in np.argsort(-np.array(d["loss_vs_cv"]))[:a.worst]:
            r = rows[i]
            worst.append(f"| {source} | {r[0]:.1f} | {r[1]:+.2f} | {r[2]:+.3f} | {r[3]:.1f}, {r[4]:+.1f} | "
                         f"{r[5]:.1f}, {r[6]:+.1f} | {r[0] * r[7]:.1f} | {d['loss_vs_cv'][i]:+.2f} |")
    lines += ["", "Largest losses against CV:", "",
              "| source | speed (m/s) | accel (m/s²) | heading rate (rad/s) | true end (m) | model end (m) | CV end x (m) | "
              "model − CV error (m) |", "|---|---:|---:|---:|---|---|---:|---:|", *worst]
    text = "\n".join(lines) + "\n"
    print(text)
    if a.out:
        atomic_write_text(Path(a.out), json.dumps({k: {kk: vv for kk, vv in v.items() if kk != "loss_vs_cv"}
                                                   for k, v in results.items()}, indent=1))


if __name__ == "__main__":
    main()
