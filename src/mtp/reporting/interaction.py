"""Table I and II on real traffic: runs trained on the INTERACTION training locations' train recordings,
and the UKF / CV baselines, scored on their test recordings — pooled and per location.

    python src/report.py interaction --root <dir> \
        --group "MTP-angle M=3=outputs/interaction/mtp_angle-3-seed*" --group "STP=outputs/interaction/stp-seed*" \
        [--baselines ukf,cv] [--per-location] [--data-dir data] [--out docs/results/interaction]

Each ``--group LABEL=GLOB`` names run folders (one per seed) of ``experiment=interaction`` (or a
variant of it); every run's best checkpoint by ``val/ade`` on the val recordings (``train_metrics.json``'s
``best_checkpoint``; no test recording chooses it) is evaluated with ``src/eval.py ckpt_path=…
data=interaction data.root=… data.samples.stride=10 split=test`` (its raster is the checkpoint's), the
baselines once (they are deterministic) with the CPU raster's shards. ``--per-location`` also scores
every location on its own, from the same pass (``evaluation.group_by`` by the location in each sample's
scene id; the numbers of ``data.source.locations=[<one>]``, whose test recordings are the same since
each location is split on its own). Writes ``table.md`` — Table I in the paper's columns (displacement,
along- and cross-track @1s, @6s and averaged over the 6 s, the paper's selected mode), Table II
(displacement @6s per maneuver), the leaderboard metrics (minADE / minFDE / miss rate over the modes),
the mode calibration (ECE), all mean ± std over seeds, the paper's findings and the goals of real
traffic decided by ``mtp.reporting.findings``' paired rule (see ``goals``) — and ``results.json`` into
``--out``. The findings and goals read the rows by label: ``MTP-angle M=3``, ``STP``, ``state only``,
``UKF``, ``CV`` (and the paper's other labels: ``ME M=3``, ``MTP-disp M=3``, ...). The baselines are
deterministic, so their one evaluation stands for every seed in the paired comparisons (std 0).
Evaluations are cached under ``--cache`` by run (and the checkpoint's size and time).

``results.json`` keeps every evaluation the tables use (format 2: per scope and label, one record a
run: its folder's name, seed, sample count, metrics and results), so that ``--earlier <results.json>``
puts the rows of an earlier table beside new runs without their run folders or checkpoints: a run of
an earlier table is replaced by a ``--group`` run of the same folder name and label, and the baselines
evaluated now replace the earlier ones.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from mtp.cli import REPO_ROOT as ROOT
from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, LOCATION_OF_SCENE, TRAINING_LOCATIONS
from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import _fmt, markdown, table1_cells, table2_cells
from mtp.hardware import describe_cpu
from mtp.reporting import findings as paper_findings
from mtp.reporting.runs import portable_group, run_groups, run_seed
from mtp.reporting.transfer import INTERACTION_DATA as DATA
from mtp.reporting.transfer import chosen_checkpoint, evaluate, merge_groups, read_earlier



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
        cells.append([label, *(_fmt(_pick(runs, k)) for k in ("min_ade_", "min_fde_", "miss_rate_")),
                      "— (one mode)" if single else _fmt(ece), f"{runs[0]['samples']:,}"])
    return markdown(head, cells)


BASELINES = ("UKF", "CV")
FORMAT = 2          # results.json: {"format": 2, "scopes": {scope: {label: [record, ...]}}}
RECORD_KEYS = ("run", "config", "samples", "model", "metrics", "results")


def record(run: str, res: dict) -> dict:
    """What results.json keeps of one evaluation: enough for every table and verdict of this script
    (``config`` holds only the seed)."""
    return {"run": run, "config": {"seed": run_seed(res)}, "samples": res["samples"], "model": res.get("model") or {},
            "metrics": res["metrics"], "results": res["results"]}


def load_earlier(path: Path) -> dict[str, dict[str, list[dict]]]:
    """The records of an earlier table's results.json, {scope: {label: [record]}}; a file of another
    format or with an incomplete record is a one-line error naming it."""
    data = read_earlier(path)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise SystemExit(f"error: --earlier {path}: not a results.json of format {FORMAT} (one record per run); "
                         f"a table written before it keeps only metrics and cannot be rebuilt")
    scopes = data.get("scopes") or {}
    for scope, rows in scopes.items():
        for label, recs in rows.items():
            for i, rec in enumerate(recs):
                missing = [k for k in RECORD_KEYS if k not in rec]
                if missing:
                    raise SystemExit(f"error: --earlier {path}: {scope} / {label} record {i} lacks "
                                     f"{', '.join(missing)}")
    return scopes


def merge(now: dict[str, list[dict]], earlier: dict[str, list[dict]], baselines: set[str]) -> dict[str, list[dict]]:
    """This table's rows of one scope with an earlier table's: an earlier record stays unless a run of
    the same name has the label now, and an earlier baseline only when it is not evaluated now; the
    rows in the order of ``now`` and then of ``earlier``, each row's runs in seed order."""
    out = merge_groups(now, {label: recs for label, recs in earlier.items() if label not in baselines})
    trained = {label: sorted(runs, key=run_seed) for label, runs in out.items() if label not in BASELINES}
    return trained | {label: runs for label, runs in out.items() if label in BASELINES}
BETTER = {"a": "met", "b": "missed", "neither": "inconclusive"}   # paper_findings.better's answer as a verdict


def per_seed(rows: dict[str, list[dict]]) -> dict[str, list[dict]]:
    """The rows with each baseline's one evaluation repeated once per seed the trained rows have (a
    deterministic baseline is the same on every seed), so that the paired rule can compare with it."""
    seeds = sorted({run_seed(r) for label, runs in rows.items() if label not in BASELINES for r in runs})
    out = {}
    for label, runs in rows.items():
        if label in BASELINES and len(runs) == 1 and seeds:
            runs = [{**runs[0], "config": {**(runs[0].get("config") or {}), "seed": seed}} for seed in seeds]
        out[label] = runs
    return out


def _against(a: list[dict] | None, b: list[dict] | None, bound: float, text: str) -> tuple[str, str]:
    """Whether a's @6s error over b's, over their shared seeds, is within ``bound``: 'met' when its mean
    + 2 SE is at or below it, 'missed' when its mean − 2 SE is above it, else 'inconclusive'."""
    ratio = paper_findings.paired(a, b, pair=lambda x, y: x / y) if a and b else None
    if ratio is None:
        return "not measured", "fewer than 2 shared seeds" if a and b else "rows missing"
    mean, se, n = ratio
    verdict = "met" if mean + 2 * se <= bound else "missed" if mean - 2 * se > bound else "inconclusive"
    return verdict, f"{text} {mean:.3f} ± {se:.3f} (n={n}) against {bound}"


def goals(rows: dict[str, list[dict]]) -> list[tuple[str, str, str]]:
    """(goal, verdict, the measurement) for the goals on real traffic, each by a stated rule over the
    seeds the rows share: a ratio of @6s errors is within its bound when its mean + 2 SE is (missed
    when mean − 2 SE is beyond it, else inconclusive); "better at 1 s" and "M = 3 beats M = 1" are
    ``mtp.reporting.findings.better`` (the paired difference beyond 2 SE)."""
    main = rows.get("MTP-angle M=3")

    def better(other: str, horizon: str) -> tuple[str, str]:
        if not (main and rows.get(other)):
            return "not measured", "rows missing"
        v, text = paper_findings.better(main, rows[other], lambda res: paper_findings.displacement(res, horizon))
        return BETTER.get(v, "not measured"), text

    out = [(f"MTP-angle M=3 @6s ≤ 0.4 × {base}", *_against(main, rows.get(base), 0.4, f"MTP-angle M=3 / {base} @6s"))
           for base in BASELINES]
    for base in BASELINES:
        verdict, text = better(base, "at_1s")
        out.append((f"MTP-angle M=3 better than {base} at 1 s", verdict, f"{base} − MTP-angle M=3 @1s {text}"))
    out.append(("the raster earns its place: raster + state ≥ 25 % better than the state only at 6 s",
                *_against(main, rows.get("state only"), 0.75, "MTP-angle M=3 / state only @6s")))
    verdict, text = better("STP", "at_6s")
    out.append(("multimodality earns its place: M = 3 beats M = 1 (STP) at 6 s", verdict,
                f"STP − MTP-angle M=3 @6s {text}"))
    return out


def verdict_lines(rows: dict[str, list[dict]]) -> list[str]:
    """The goals and the paper's findings as Markdown."""
    rows = per_seed(rows)
    lines = ["### The goals on real traffic, by rule\n",
             "A ratio of errors is within its bound when its mean over the shared seeds + 2 standard errors is "
             "(missed when the mean − 2 SE is beyond it, else inconclusive); a row is better than another "
             "when their paired difference over the seeds exceeds 2 SE. Ratios and differences of the @6s "
             "(or @1s) displacement of the selected mode, mean ± SE.\n"]
    lines += [f"- **{name} — {verdict}.** {detail}" for name, verdict, detail in goals(rows)]
    lines += ["", "### The paper's findings, by rule\n"] + paper_findings.markdown(rows)
    return lines


def same_test_set(scope: str, rows: dict[str, list[dict]]) -> None:
    """A one-line error unless every run of every row was scored on as many samples (an earlier
    table of other data or settings cannot share this one)."""
    counts = {(label, r["run"]): r["samples"] for label, runs in rows.items() for r in runs}
    if len(set(counts.values())) > 1:
        raise SystemExit(f"error: {scope}: the rows were scored on different test sets (samples per row and run: "
                         + ", ".join(f"{label} {run} {n:,}" for (label, run), n in counts.items())
                         + "): --earlier must come from the same data and settings")


def scored(out: Path, args: list[str], ckpt: Path | None, locations: list[str]) -> list[tuple[str, dict]]:
    """``[(scope, evaluation)]`` of one pass over the test recordings of every location into ``out``:
    ``all`` and, for each of ``locations``, that location's own samples (``evaluation.group_by`` by the
    location in each sample's scene id: the numbers of an evaluation of that location alone). A cached
    evaluation without the locations is made again."""
    by = [f"evaluation.group_by='{LOCATION_OF_SCENE}'"] if locations else []
    res = evaluate(out, *args, *by, ckpt=ckpt, split="test")
    if locations and "groups" not in res:
        (out / "metrics.json").unlink()
        res = evaluate(out, *args, *by, ckpt=ckpt, split="test")
    found = []
    for loc in locations:
        if loc not in res["groups"]:
            raise SystemExit(f"error: {out}: no test samples of {loc} (the locations scored: "
                             f"{', '.join(res['groups']) or 'none'})")
        found.append((loc, json.loads((out / "groups" / loc / "metrics.json").read_text())))
    return [("all", res), *found]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``report.py interaction``'s options."""
    p.add_argument("--root", required=True, help="the INTERACTION release folder (maps/, recorded_trackfiles/)")
    p.add_argument("--group", action="append", default=[], help="LABEL=GLOB of run folders (one per seed)")
    p.add_argument("--baselines", default="ukf,cv")
    p.add_argument("--per-location", action="store_true")
    p.add_argument("--locations", default=",".join(sorted(TRAINING_LOCATIONS)))
    p.add_argument("--data-dir", default=str(ROOT / "data"), help="paths.data_dir (the precomputed shards)")
    p.add_argument("--cache", default=str(ROOT / "outputs" / "interaction_table"))
    p.add_argument("--out", default=str(ROOT / "outputs" / "interaction_table" / "report"))
    p.add_argument("--earlier", action="append", default=[], type=Path,
                   help="an earlier table's results.json (format 2): its rows join this table's")


def run(a: argparse.Namespace) -> str:
    """The INTERACTION table of ``add_arguments``' options: writes ``table.md`` and ``results.json``, returns the
    page."""
    earlier = [load_earlier(path) for path in a.earlier]
    locations = [x for x in a.locations.split(",") if x]
    held = sorted(set(locations) & set(HELD_OUT_LOCATIONS))
    if held:
        raise SystemExit(f"error: --locations names held-out locations ({', '.join(held)}): they are measured "
                         f"only by the cross-location test, never in this table")
    common = DATA + [f"data.root={a.root}", f"paths.data_dir={a.data_dir}"]
    scopes = ["all"] + (locations if a.per_location else [])
    groups = run_groups(a.group, trained=True)
    cache = Path(a.cache)
    results: dict[str, dict[str, list[dict]]] = {scope: {} for scope in scopes}
    evaluated = [(label, run.name, ckpt, [f"ckpt_path={ckpt}"])
                 for label, runs in groups for run in runs for ckpt in [chosen_checkpoint(run)]]
    evaluated += [(b.upper(), f"baseline-{b}", None, [f"baseline={b}",
                                                      "raster=cpu"]) for b in a.baselines.split(",") if b]
    for label, name, ckpt, what in evaluated:
        for scope, res in scored(cache / f"{name}-all", [*what, *common], ckpt, locations if a.per_location else []):
            results[scope].setdefault(label, []).append(record(name, res))
    for scope in scopes:
        for old in earlier:
            results[scope] = merge(results[scope], old.get(scope, {}), set(results[scope]) & set(BASELINES))
        same_test_set(scope, results[scope])
    cpu = describe_cpu()
    lines = ["# Table I and II on real traffic: INTERACTION test recordings\n",
             "Made by `python src/report.py interaction --root <dir> "
             + " ".join(f'--group "{portable_group(g)}"' for g in a.group)
             + (" --per-location" if a.per_location else "")
             + "".join(f" --earlier {path}" for path in a.earlier)
             + f"` on {cpu}. Errors in metres of the paper's selected mode (p >= 0.2, the most probable else); "
               "mean ± std over the seeds of a row."
             + (" The rows of `--earlier` were evaluated when its table was made (its own command and machine)."
                if a.earlier else "") + "\n"]
    for scope in scopes:
        rows = list(results[scope].items())
        title = "all seven locations" if scope == "all" else scope
        lines.append(f"## {title} ({rows[0][1][0]['samples']:,} test samples)\n")
        lines.append("### Table I\n\n" + markdown(*table1_cells(rows)) + "\n")
        lines.append("### Table II (displacement @6s per maneuver)\n\n" + markdown(*table2_cells(rows)) + "\n")
        lines.append("### Over the modes, and the mode calibration\n\n" + leaderboard(rows) + "\n")
        if scope == "all":
            lines += verdict_lines(results[scope]) + [""]
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "table.md", "\n".join(lines))
    atomic_write_text(out / "results.json", json.dumps({"format": FORMAT, "scopes": results}, separators=(",", ":")))
    return "\n".join(lines)
