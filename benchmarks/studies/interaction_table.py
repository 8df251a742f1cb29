"""Table I and II on real traffic: runs trained on the INTERACTION training locations' train recordings,
and the UKF / CV baselines, scored on their test recordings — pooled and per location.

    python benchmarks/studies/interaction_table.py --root /data/interaction \
        --group "MTP-angle M=3=outputs/interaction/mtp_angle-3-seed*" --group "STP=outputs/interaction/stp-seed*" \
        [--baselines ukf,cv] [--per-location] [--data-dir data] [--out docs/results/interaction]

Each ``--group LABEL=GLOB`` names run folders (one per seed) of ``experiment=interaction`` (or a
variant of it); every run's best checkpoint by ``val/ade`` on the val recordings (``train_metrics.json``'s
``best_checkpoint``; no test recording chooses it) is evaluated with ``src/eval.py ckpt_path=…
data=interaction data.root=… data.samples.stride=10 split=test`` (its raster is the checkpoint's), the
baselines once (they are deterministic) with the CPU raster's shards. ``--per-location`` also scores
every location on its own (``data.source.locations=[<one>]``: the same test recordings, since each
location is split on its own). Writes ``table.md`` — Table I in the paper's columns (displacement,
along- and cross-track @1s, @6s and averaged over the 6 s, the paper's selected mode), Table II
(displacement @6s per maneuver), the leaderboard metrics (minADE / minFDE / miss rate over the modes),
the mode calibration (ECE), all mean ± std over seeds — and ``results.json`` into ``--out``.
Evaluations are cached under ``--cache`` by run and location (and the checkpoint's size and time).
"""
import argparse
import glob
import json
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
os.environ.setdefault("MTP_ROOT", str(ROOT))

from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, TRAINING_LOCATIONS  # noqa: E402
from mtp.data.store import atomic_write_text  # noqa: E402
from mtp.evaluation.tables import _fmt, markdown, table1_cells, table2_cells  # noqa: E402
from mtp.hardware import describe_cpu  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from real_transfer import chosen_checkpoint, evaluate, finished  # noqa: E402

DATA = ["data=interaction", "data.samples.stride=10"]


def _pick(runs, prefix: str) -> list:
    """Each run's metric ``<prefix><M>`` (its own mode count: min_ade_3, miss_rate_1, ...)."""
    out = []
    for r in runs:
        keys = [k for k in r["metrics"] if k.startswith(prefix) and k[len(prefix):].isdigit()]
        out.append(r["metrics"][keys[0]] if keys else None)
    return out


def leaderboard(rows) -> str:
    """minADE / minFDE / miss rate over each row's own M modes (2 m, the Argoverse rule), mode ECE."""
    head = ["Method", "minADE (M)", "minFDE (M)", "miss rate (M, 2 m)", "mode ECE", "samples"]
    cells = []
    for label, runs in rows:
        ece = [r["metrics"].get("mode_ece") for r in runs]
        single = all("min_ade_1" in r["metrics"] for r in runs)
        cells.append([label, _fmt(_pick(runs, "min_ade_")), _fmt(_pick(runs, "min_fde_")), _fmt(_pick(runs, "miss_rate_")),
                      "— (one mode)" if single else _fmt(ece), f"{runs[0]['samples']:,}"])
    return markdown(head, cells)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--root", required=True, help="the INTERACTION release folder (maps/, recorded_trackfiles/)")
    p.add_argument("--group", action="append", default=[], help="LABEL=GLOB of run folders (one per seed)")
    p.add_argument("--baselines", default="ukf,cv")
    p.add_argument("--per-location", action="store_true")
    p.add_argument("--locations", default=",".join(sorted(TRAINING_LOCATIONS)))
    p.add_argument("--data-dir", default=str(ROOT / "data"), help="paths.data_dir (the precomputed shards)")
    p.add_argument("--cache", default=str(ROOT / "outputs" / "interaction_table"))
    p.add_argument("--out", default=str(ROOT / "outputs" / "interaction_table" / "report"))
    a = p.parse_args()
    locations = [x for x in a.locations.split(",") if x]
    held = sorted(set(locations) & set(HELD_OUT_LOCATIONS))
    if held:
        raise SystemExit(f"error: --locations names held-out locations ({', '.join(held)}): they are measured "
                         f"only by the cross-location test, never in this table")
    common = DATA + [f"data.root={a.root}", f"paths.data_dir={a.data_dir}"]
    scopes = {"all": []} | ({loc: [f"data.source.locations=[{loc}]"] for loc in locations} if a.per_location else {})
    groups = []
    for spec in a.group:
        label, pattern = spec.rsplit("=", 1) if "=" in spec else (spec, spec)   # labels hold "M=3"
        runs = sorted(Path(r) for r in glob.glob(pattern))
        if not runs:
            raise SystemExit(f"error: --group {label}: no run folder matches {pattern}")
        unfinished = [str(r) for r in runs if not finished(r)]
        if unfinished:
            raise SystemExit(f"error: --group {label}: {', '.join(unfinished)} has not finished training")
        groups.append((label, runs))
    cache = Path(a.cache)
    results: dict[str, dict[str, list[dict]]] = {scope: {} for scope in scopes}
    for scope, extra in scopes.items():
        for label, runs in groups:
            for run in runs:
                ckpt = chosen_checkpoint(run)
                out = cache / f"{run.name}-{scope}"
                results[scope].setdefault(label, []).append(
                    evaluate(out, f"ckpt_path={ckpt}", *common, *extra, ckpt=ckpt, split="test"))
        for b in [x for x in a.baselines.split(",") if x]:
            out = cache / f"baseline-{b}-{scope}"
            results[scope].setdefault(b.upper(), []).append(
                evaluate(out, f"baseline={b}", "raster=cpu", *common, *extra, split="test"))
    cpu = describe_cpu()
    lines = ["# Table I and II on real traffic: INTERACTION test recordings\n",
             "Made by `python benchmarks/studies/interaction_table.py --root <dir> "
             + " ".join(f'--group "{g}"' for g in a.group) + (" --per-location" if a.per_location else "")
             + f"` on {cpu}. Errors in metres of the paper's selected mode (p >= 0.2, the most probable else); "
               "mean ± std over the seeds of a row.\n"]
    for scope in scopes:
        rows = list(results[scope].items())
        title = "all seven locations" if scope == "all" else scope
        lines.append(f"## {title} ({rows[0][1][0]['samples']:,} test samples)\n")
        lines.append("### Table I\n\n" + markdown(*table1_cells(rows)) + "\n")
        lines.append("### Table II (displacement @6s per maneuver)\n\n" + markdown(*table2_cells(rows)) + "\n")
        lines.append("### Over the modes, and the mode calibration\n\n" + leaderboard(rows) + "\n")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "table.md", "\n".join(lines))
    atomic_write_text(out / "results.json", json.dumps(
        {scope: {label: [r["metrics"] for r in runs] for label, runs in rows.items()} for scope, rows in results.items()},
        indent=1))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
