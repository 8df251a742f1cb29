"""Where MTP stands on INTERACTION's benchmark (the INTERPRET challenge's single-agent protocol,
``experiment=interpret``): the runs' and baselines' test evaluations, pooled and per location, beside the
published rows.

    python src/report.py interpret \
        --group "MTP-angle M=6=<runs>/interpret-seed*" --group "CV=<runs>/interpret-cv" \
        --group "UKF=<runs>/interpret-ukf" \
        [--out docs/results/interpret]

Each ``--group LABEL=GLOB`` names run folders (one per seed) whose ``metrics.json`` is the test evaluation
``train.py experiment=interpret … test_after_fit=true`` (or ``baseline=cv|ukf``) wrote: the preset scores
every location on its own in the same pass (``groups``). Writes ``table.md`` (minADE₆ / minFDE₆ / MR₆,
minADE₁ / minFDE₁ / MR₁ and the selected mode's displacement @3s; mean ± std over seeds; per location) and
``results.json`` (every run's numbers, by scope and label) into ``--out``.
"""
from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import markdown
from mtp.reporting.runs import cell as runs_cell
from mtp.reporting.runs import run_groups

COLUMNS = (("interpret_min_ade_6", "minADE₆"), ("interpret_min_fde_6", "minFDE₆"), ("interpret_miss_rate_6", "MR₆"),
           ("interpret_min_ade_1", "minADE₁"), ("interpret_min_fde_1", "minFDE₁"), ("interpret_miss_rate_1", "MR₁"),
           ("at_3s", "selected @3s"))

COLUMNS_COMPACT = ("interpret_min_ade_6", "interpret_min_fde_6", "interpret_miss_rate_6")

# Published on INTERACTION's validation set under this protocol (minADE₆, minFDE₆ in metres): each row with
# where it was read.
PUBLISHED = (
    ("TNT (Zhao et al., CoRL 2020)", 0.21, 0.67,
     "the paper's INTERACTION table as Papers with Code records it (paperswithcode.com/paper/"
     "tnt-target-driven-trajectory-prediction)"),
)


def scopes(res: dict) -> dict[str, dict]:
    """{"all": flat metrics, <location>: flat metrics} of one evaluation."""
    out = {"all": dict(res["metrics"], samples=res["samples"])}
    for loc, g in sorted((res.get("groups") or {}).items()):
        out[loc] = dict(g["metrics"], samples=g["samples"])
    return out


def cell(values: list) -> str:
    return runs_cell(values, 3)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``report.py interpret``'s options."""
    p.add_argument("--group", action="append", required=True, help="LABEL=GLOB of run folders (one per seed)")
    p.add_argument("--out", default="docs/results/interpret")


def run(args: argparse.Namespace) -> str:
    """The benchmark's table of ``add_arguments``' options: writes ``table.md`` and ``results.json``, returns the
    page."""
    groups = run_groups(args.group, need="metrics.json")
    records: dict[str, dict[str, list]] = {}
    for label, runs in groups:
        for run in runs:
            res = json.loads((run / "metrics.json").read_text())
            if res["model"].get("horizon", 30) != 30 and "interpret" not in res["results"]:
                raise SystemExit(f"{run}: not an evaluation of the INTERPRET protocol (no results.interpret)")
            for scope, m in scopes(res).items():
                records.setdefault(scope, {}).setdefault(label, []).append(
                    {"run": run.name, "seed": (res.get("config") or {}).get("seed"), **m})
    samples = {scope: {label: rs[0]["samples"] for label, rs in rows.items()} for scope, rows in records.items()}
    for scope, by_label in samples.items():
        if len(set(by_label.values())) > 1:
            raise SystemExit(f"{scope}: the groups were scored on different cases ({by_label})")
    shown = [f'--group "{g.rpartition("=")[0]}=<runs>/{os.path.basename(g.rpartition("=")[2])}"' for g in args.group]
    lines = ["# INTERACTION's benchmark protocol (INTERPRET single-agent): our test recordings", "",
             "Command (`<runs>`: the folder of the run folders): `python src/report.py interpret " +
             " ".join(shown) + "`", ""]
    first = groups[0][0]
    compact = [[loc, f"{next(iter(samples[loc].values())):,}"] +
               [cell([r.get(k) for r in rows[first]]) for k in COLUMNS_COMPACT] +
               [cell([r.get("interpret_min_fde_6") for r in rows[label]]) for label, _ in groups[1:] if label in rows]
               for loc, rows in records.items() if loc != "all" and first in rows]
    per_location = []
    if compact:
        per_location = [f"## Per location: {first} and the others' minFDE₆", "",
                  markdown(["location", "cases"] + [f"{first} {t}" for t in ("minADE₆", "minFDE₆", "MR₆")] +
                           [f"{label} minFDE₆" for label, _ in groups[1:]], compact), ""]
    head = ["Method"] + [t for _, t in COLUMNS]
    for scope, rows in records.items():
        n = next(iter(samples[scope].values()))
        lines += [f"## {'Pooled over the seven training locations' if scope == 'all' else scope} ({n:,} cases)", ""]
        cells = [[f"{label} (n={len(rs)})" if len(rs) > 1 else label] +
                 [cell([r.get(k) for r in rs]) for k, _ in COLUMNS] for label, rs in rows.items()]
        if scope == "all":
            cells += [[f"{name} — published, INTERACTION val", f"{ade:.2f}", f"{fde:.2f}"] +
                      ["—"] * (len(COLUMNS) - 2) for name, ade, fde, _ in PUBLISHED]
        lines += [markdown(head, cells), ""]
        if scope == "all":
            lines += per_location
    read = "; ".join(f"{name}: {where}" for name, _, _, where in PUBLISHED)
    lines += [f"Published rows, where read: {read}.", ""]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "table.md", "\n".join(lines))
    atomic_write_text(out / "results.json", json.dumps({"format": 1, "scopes": records}, indent=1, sort_keys=True))
    return "\n".join(lines)
