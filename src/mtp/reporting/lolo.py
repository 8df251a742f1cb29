"""Generalization to new places: the leave-one-location-out grid (``sweeps/interaction_lolo.yaml``) as one table.

    python src/report.py lolo <runs>/sweeps/interaction_lolo [--out docs/results/lolo]

The sweep folder holds ``mtp-seed<k>/<LOCATION>/``, ``cv-seed0/<LOCATION>/`` and ``ukf-seed0/<LOCATION>/``: runs
trained without ``<LOCATION>`` whose test evaluation scored every location on its own (``groups``). Per left-out
location, from the same run: the model's @6s and mode ECE on the location it never saw, on the six it trained on
(their test recordings, pooled by samples), and CV's and the UKF's @6s on the same samples; the ratios to CV and
the UKF; mean ± std over the model's seeds. Calibration under shift: the mode temperature fitted on the new place
(``mode_temperature``: the T of least NLL there) and the mode ECE there at the temperature the *other* left-out
locations of the same seed fitted (their median, at the nearest point of the place's temperature grid:
``groups/<LOCATION>/metrics.json`` ``results.mode_calibration.temperature``) — what a temperature chosen on new
places would give on one more. Writes ``table.md`` and ``results.json`` into ``--out``.

``--arm <name> --against <other>``: a lever's runs (``<name>-seed<k>/``) paired with another arm's of the same seed
and left-out place: per place the @6s ratio where it never trained and on the six it saw, the ECE change there,
and under the table all pairs pooled (geometric means of the ratios, how many pairs are better; ``results.json``
then holds ``locations`` and ``pooled``).
"""
from __future__ import annotations

import argparse
import json
import math
import statistics
from pathlib import Path

from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import markdown
from mtp.reporting.runs import cell


def scores(run: Path, location: str) -> dict:
    """A run's @6s and mode ECE on ``location`` (never seen) and on the other locations (pooled by samples)."""
    res = json.loads((run / "metrics.json").read_text())
    groups = res.get("groups") or {}
    if location not in groups:
        raise SystemExit(f"{run}: no group {location} in metrics.json (evaluated without evaluation.group_by?)")
    new = groups[location]
    seen = {g: v for g, v in groups.items() if g != location}
    n = sum(v["samples"] for v in seen.values())
    pooled = sum(v["metrics"]["at_6s"] * v["samples"] for v in seen.values()) / max(n, 1)
    grid = None
    full = run / "groups" / location / "metrics.json"
    if full.is_file():
        grid = ((json.loads(full.read_text()).get("results") or {}).get("mode_calibration") or {}).get("temperature")
    return {"new": new["metrics"]["at_6s"], "new_ece": new["metrics"].get("mode_ece"), "new_samples": new["samples"],
            "new_t": new["metrics"].get("mode_temperature"), "grid": grid, "seen": pooled, "seen_samples": n}


def ece_at(grid: dict | None, t: float | None) -> float | None:
    """The ECE of a temperature grid (``results.mode_calibration.temperature``) at its point nearest ``t`` (in log)."""
    if grid is None or t is None:
        return None
    k = min(range(len(grid["grid"])), key=lambda i: abs(math.log(grid["grid"][i] / t)))
    return grid["ece"][k]


def cross_fitted(runs: dict[str, dict]) -> dict[str, tuple[float | None, float | None]]:
    """One seed's runs, {left-out location: scores}: per location, the median of the temperatures the other
    locations fitted on themselves, and the ECE there at it."""
    out = {}
    for loc, sc in runs.items():
        others = [o["new_t"] for other, o in runs.items() if other != loc and o["new_t"] is not None]
        t = statistics.median(others) if others else None
        out[loc] = (t, ece_at(sc["grid"], t))
    return out


def paired_summary(pairs: list[dict]) -> dict:
    """Every (run, plain run) pair of an arm's comparison pooled over places and seeds: the geometric mean of the
    @6s ratios where it never trained and where it did, how many pairs are better there, the mean ECE change."""
    new = [r for p in pairs for r in p["ratio"]]
    seen = [r for p in pairs for r in p["seen_ratio"]]
    ece = [e for p in pairs for e in p["ece_change"]]

    def gmean(x):
        return math.exp(sum(map(math.log, x)) / len(x)) if x else None
    return {"pairs": len(new), "places": sum(1 for p in pairs if p["ratio"]), "new_ratio": gmean(new),
            "new_better": sum(r < 1 for r in new), "seen_ratio": gmean(seen), "seen_better": sum(r < 1 for r in seen),
            "ece_change": statistics.mean(ece) if ece else None}


def arm_summary(s: dict, arm: str, against: str) -> str:
    """The line under an arm's table: its pooled pairs (:func:`paired_summary`) in words."""
    if not s["pairs"]:
        return f"No {arm} run has a {against} run of the same seed and left-out place to pair with."
    ece = "" if s["ece_change"] is None else f"; mode ECE there {s['ece_change']:+.3f} on average"
    return (f"{arm} against {against}, {s['pairs']} pairs over {s['places']} left-out places (geometric means of the "
            f"@6s ratios): **{s['new_ratio']:.2f}x where it never trained** (better in {s['new_better']} of "
            f"{s['pairs']}), {s['seen_ratio']:.2f}x on the places it saw (better in {s['seen_better']}){ece}.")


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``report.py lolo``'s options."""
    p.add_argument("sweep", type=Path, help="the sweep folder of sweeps/interaction_lolo.yaml")
    p.add_argument("--arm", default="mtp", help="whose runs: <arm>-seed<k>/ (the sweep's arm=; mtp: the preset)")
    p.add_argument("--against", default=None,
                   help="another arm: per left-out location its runs' @6s there / the against arm's (paired by seed) "
                        "and the difference of their mode ECE there")
    p.add_argument("--out", type=Path, default=None,
                   help="default docs/results/lolo, and docs/results/lolo/<arm> for another arm (never the preset's)")


def out_dir(a: argparse.Namespace) -> Path:
    """Where the table goes: ``--out``, else docs/results/lolo for the preset's runs and docs/results/lolo/<arm>
    for a lever's, so that an arm's report never writes over the preset's."""
    if a.out is not None:
        return a.out
    arm = getattr(a, "arm", "mtp")
    return Path("docs/results/lolo") if arm == "mtp" else Path("docs/results/lolo") / arm


def run(a: argparse.Namespace) -> str:
    """The leave-one-location-out table of ``add_arguments``' options: writes ``table.md`` and ``results.json``,
    returns the page."""
    arm = getattr(a, "arm", "mtp")
    against = getattr(a, "against", None)
    seeds = sorted(p for p in a.sweep.glob(f"{arm}-seed*") if p.is_dir())
    if not seeds:
        raise SystemExit(f"{a.sweep}: no {arm}-seed<k>/ folder (run sweeps/interaction_lolo.yaml"
                         + ("" if arm == "mtp" else f" arm={arm}") + " first)")
    locations = sorted({p.name for s in seeds for p in s.iterdir() if (p / "metrics.json").is_file()})
    rows, record = [], {}
    by_seed = {s.name: {loc: scores(s / loc, loc) for loc in locations if (s / loc / "metrics.json").is_file()}
               for s in seeds}
    crossed = {seed: cross_fitted(runs) for seed, runs in by_seed.items()}
    for loc in locations:
        model = [by_seed[s.name][loc] for s in seeds if loc in by_seed[s.name]]
        cross = [crossed[s.name][loc] for s in seeds if loc in by_seed[s.name]]
        base = {b: scores(a.sweep / f"{b}-seed0" / loc, loc)
                if (a.sweep / f"{b}-seed0" / loc / "metrics.json").is_file() else None for b in ("cv", "ukf")}
        ratio = {b: [m["new"] / v["new"] for m in model] if v else [] for b, v in base.items()}
        record[loc] = {"model": [{k: v for k, v in m.items() if k != "grid"} for m in model], **base,
                       "temperature_from_the_others": [{"t": t, "ece": e} for t, e in cross]}
        rows.append([loc, f"{model[0]['new_samples']:,}", f"{len(model)}", cell([m["new"] for m in model]),
                     cell([base["cv"]["new"]] if base["cv"] else []), cell([base["ukf"]["new"]] if base["ukf"] else []),
                     cell(ratio["cv"]), cell(ratio["ukf"]), cell([m["new_ece"] for m in model], 3),
                     cell([m["new_t"] for m in model]), cell([t for t, _ in cross]), cell([e for _, e in cross], 3),
                     cell([m["seen"] for m in model])])
        if against:
            pairs = [(by_seed[s.name][loc], scores(run, loc)) for s in seeds if loc in by_seed[s.name]
                     for run in [a.sweep / s.name.replace(f"{arm}-", f"{against}-", 1) / loc]
                     if (run / "metrics.json").is_file()]
            record[loc]["against"] = {"arm": against, "pairs": len(pairs),
                                      "ratio": [m["new"] / o["new"] for m, o in pairs],
                                      "seen_ratio": [m["seen"] / o["seen"] for m, o in pairs],
                                      "ece_change": [m["new_ece"] - o["new_ece"] for m, o in pairs
                                                     if m["new_ece"] is not None and o["new_ece"] is not None]}
            rows[-1][2:3] = [f"{len(model)} ({len(pairs)} paired)"]
            rows[-1] += [cell(record[loc]["against"][k], d) for k, d in (("ratio", 2), ("seen_ratio", 2),
                                                                          ("ece_change", 3))]
    head = ["left out", "its samples", "seeds", "model @6s there", "CV @6s", "UKF @6s", "model / CV", "model / UKF",
            "mode ECE there", "T fitted there", "T of the others", "ECE there at it", "model @6s on the six it saw"]
    summary = []
    if against:
        head += [f"@6s there / {against}'s", f"@6s on the six it saw / {against}'s", f"ECE there − {against}'s"]
        pooled = paired_summary([v["against"] for v in record.values()])
        summary = [arm_summary(pooled, arm, against), ""]
        record = {"locations": record, "pooled": pooled}
    text = "\n".join(["# Leave one location out: INTERACTION's training locations, one never seen per run", "",
                      "Command (`<runs>`: the folder of the run folders): `python src/report.py lolo "
                      "<runs>/sweeps/interaction_lolo" + (f" --arm {arm}" if arm != "mtp" else "")
                      + (f" --against {against}" if against else "") + "`", "", markdown(head, rows), "",
                      *summary])
    out = out_dir(a)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "table.md", text)
    atomic_write_text(out / "results.json", json.dumps(record, indent=1, sort_keys=True))
    return text
