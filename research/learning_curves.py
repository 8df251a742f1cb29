"""Learning curves of training runs: is a model still learning, and does it overfit?

    python research/learning_curves.py \
        --group "2 epochs=outputs/interaction/mtp_angle-3-seed*" \
        --group "4 epochs=outputs/interaction/mtp_angle-3-4ep-seed*" \
        [--metric val/at_6s] [--tail 1000] [--out outputs/learning_curves]

Each ``--group LABEL=GLOB`` names run folders (one per seed); each run's ``metrics.csv`` (the CSV
logger's, kept whole across resumes: ``mtp.run.csv_log``) gives, per validation (once an epoch), the
validation metrics, and the training loss averaged over the last ``--tail`` optimizer steps before
that validation (the rows of ``train/loss``, logged every ``trainer.log_every_n_steps``). Runs still
training are read as far as they got. Writes into ``--out``:

- ``curves.md``: per group and epoch, mean ± std over the runs that reached it of ``--metric`` and
  ``val/loss``, the training loss of the epoch's tail and the gap ``val/loss − train loss`` (a gap
  near 0 with a metric still falling means the model underfits: more steps or capacity help; a
  growing gap means it overfits: more data or regularisation help), and the change of ``--metric``
  from the epoch before;
- ``curves.png``: left the training loss (mean of every 10 logged rows) and ``val/loss`` against the
  optimizer step, right ``--metric`` against the epoch, one colour per group, one line per run.

The losses are the training objective of each run's method (for MTP the classification plus the
best mode's regression loss), so they compare runs of one method, not methods. ``val/loss`` is on the
run's validation samples (``trainer.limit_val_batches``), the training loss on the batches trained,
with the run's augmentation.
"""
from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mtp.reporting.findings import mean_std  # noqa: E402
from mtp.reporting.runs import portable_group, run_groups, write_page  # noqa: E402


def read_curve(run: Path, metric: str, tail: int) -> dict:
    """One run's ``metrics.csv`` as ``{"train": [(step, loss)], "val": [{"epoch", "step", metric,
    "val/loss", "train_tail"}]}``; one-line errors for a missing file or column."""
    path = run / "metrics.csv"
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    except OSError as e:
        raise SystemExit(f"error: {path}: cannot read it ({e.strerror}); is {run} a training run folder?") from None
    columns = set(rows[0]) if rows else set()
    missing = [c for c in ("epoch", "step", "train/loss") if c not in columns]
    if missing:
        raise SystemExit(f"error: {path}: no column {', '.join(missing)} (expected the CSV logger's metrics.csv of a "
                         "training run)")
    if "val/loss" in columns and metric not in columns:
        raise SystemExit(f"error: {path}: no column {metric} (--metric names a logged validation column, e.g. "
                         f"{', '.join(sorted(c for c in columns if c.startswith('val/'))[:4])})")
    train = [(int(r["step"]), float(r["train/loss"])) for r in rows if r["train/loss"]]
    val = []
    for r in rows if "val/loss" in columns else []:
        if not r[metric] or not r["val/loss"]:
            continue
        step = int(r["step"])
        recent = [loss for s, loss in train if step - tail < s <= step]
        val.append({"epoch": int(r["epoch"]), "step": step, metric: float(r[metric]), "val/loss": float(r["val/loss"]),
                    "train_tail": statistics.fmean(recent) if recent else float("nan")})
    return {"train": train, "val": val}


def summarize(curves: list[dict], metric: str) -> list[dict]:
    """Per epoch (in order) over the runs that reached it: the mean and std of ``metric``,
    ``val/loss``, the training loss's tail and the gap, and ``metric``'s mean change from the epoch
    before (over the runs that have both)."""
    epochs = sorted({v["epoch"] for c in curves for v in c["val"]})
    out = []
    for e in epochs:
        at = [next((v for v in c["val"] if v["epoch"] == e), None) for c in curves]
        rows = [v for v in at if v is not None]

        before = [next((v for v in c["val"] if v["epoch"] == e - 1), None) for c in curves]
        change = [v[metric] - b[metric] for v, b in zip(at, before) if v is not None and b is not None]
        out.append({"epoch": e, "runs": len(rows), "metric": mean_std([v[metric] for v in rows]),
                    "val_loss": mean_std([v["val/loss"] for v in rows]),
                    "train_loss": mean_std([v["train_tail"] for v in rows]),
                    "gap": mean_std([v["val/loss"] - v["train_tail"] for v in rows]),
                    "change": statistics.fmean(change) if change else None})
    return out


def markdown(specs: list[str], summaries: dict[str, list[dict]], metric: str, tail: int) -> list[str]:
    lines = ["# Learning curves", "", "`python research/learning_curves.py "
             + " ".join(f'--group "{portable_group(spec)}"' for spec in specs)
             + f" --metric {metric} --tail {tail}`", "",
             f"Per epoch, mean ± std over the runs that reached it; train loss: the mean over the last {tail} steps "
             "before the epoch's validation; gap: val/loss − train loss; change: the mean change of "
             f"{metric} from the epoch before.", "",
             f"| group | epoch | runs | {metric} | change | val/loss | train loss | gap |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for label, rows in summaries.items():
        for r in rows:
            change = "–" if r["change"] is None else f"{r['change']:+.3f}"
            lines.append(f"| {label} | {r['epoch']} | {r['runs']} | {r['metric'][0]:.3f} ± {r['metric'][1]:.3f} | "
                         f"{change} | {r['val_loss'][0]:.3f} ± {r['val_loss'][1]:.3f} | "
                         f"{r['train_loss'][0]:.3f} ± {r['train_loss'][1]:.3f} | {r['gap'][0]:+.3f} ± "
                         f"{r['gap'][1]:.3f} |")
    return lines + [""]


def draw(path: Path, curves: dict[str, list[dict]], metric: str) -> None:
    from mtp.evaluation.plots import plt, save

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    for i, (label, runs) in enumerate(curves.items()):
        colour = f"C{i}"
        for j, c in enumerate(runs):
            steps, losses = zip(*c["train"]) if c["train"] else ((), ())
            k = 10
            smooth = [(steps[n + k // 2], statistics.fmean(losses[n:n + k])) for n in range(0, len(losses) - k + 1, k)]
            if smooth:
                ax.plot(*zip(*smooth), color=colour, alpha=0.45, lw=1, label=f"{label}: train" if j == 0 else None)
            ax.plot([v["step"] for v in c["val"]], [v["val/loss"] for v in c["val"]], "o-", color=colour, lw=1.5,
                    label=f"{label}: val" if j == 0 else None)
            bx.plot([v["epoch"] for v in c["val"]], [v[metric] for v in c["val"]], "o-", color=colour,
                    label=label if j == 0 else None)
    ax.set(xlabel="optimizer step", ylabel="loss", title="training loss (smoothed) and val/loss")
    bx.set(xlabel="epoch", ylabel=metric, title=f"{metric} per epoch (one line a run)")
    bx.xaxis.get_major_locator().set_params(integer=True)
    for a in (ax, bx):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    save(fig, path)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--group", action="append", required=True, help="LABEL=GLOB of run folders (one per seed)")
    p.add_argument("--metric", default="val/at_6s", help="a validation column of metrics.csv")
    p.add_argument("--tail", type=int, default=1000, help="optimizer steps of training loss before each validation")
    p.add_argument("--out", default=str(ROOT / "outputs" / "learning_curves"))
    a = p.parse_args()
    groups = dict(run_groups(a.group))
    curves = {label: [read_curve(r, a.metric, a.tail) for r in runs] for label, runs in groups.items()}
    empty = [str(r) for label, runs in groups.items() for r, c in zip(runs, curves[label]) if not c["val"]]
    if empty:
        raise SystemExit(f"error: {', '.join(empty)}: no validation logged yet (wait for the first epoch's end)")
    summaries = {label: summarize(c, a.metric) for label, c in curves.items()}
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    page = write_page(out, "curves", markdown(a.group, summaries, a.metric, a.tail),
                      draw=lambda path: draw(path, curves, a.metric), caption="learning curves")
    print(page.read_text())


if __name__ == "__main__":
    main()
