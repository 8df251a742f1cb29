"""How confident the modes are where a model is scored: the temperature its mode probabilities would need there.

    python research/mode_temperature.py --group "INTERACTION val=<runs>/calib/interaction-val-seed*" \
        --group "nuScenes=<runs>/calib/nuscenes-seed*" [--per-group] [--out docs/results/mode_temperature]

Every ``--group LABEL=GLOB`` names evaluation folders (``eval.py`` outputs, one checkpoint each, e.g. one per seed).
From each ``metrics.json``'s ``results.mode_calibration`` (:class:`mtp.metrics.ModeCalibration` with its temperature
grid): the mode ECE as the model predicts (T = 1), the T of least NLL on those samples (``fitted``: > 1, the modes are
over-confident there), the mean NLL of the best-matching mode at T = 1 and at the fitted T, and the ECE at the fitted
T (on the samples it was fitted on: a lower bound of what a temperature can do there). Rows: mean ± std over the
group's folders. ``--per-group`` adds a row per ``groups/<name>/`` of the evaluations (``evaluation.group_by``).
Writes ``table.md`` and ``results.json`` into ``--out``.
"""
import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mtp.reporting.runs import cell, portable_group, run_groups, write_table  # noqa: E402


def numbers(folder: Path) -> dict:
    """One evaluation folder's calibration numbers (a one-line error where it has no temperature grid)."""
    res = json.loads((folder / "metrics.json").read_text())
    cal = (res.get("results") or {}).get("mode_calibration") or {}
    temp = cal.get("temperature")
    if temp is None:
        raise SystemExit(f"error: {folder / 'metrics.json'}: results.mode_calibration has no temperature grid "
                         "(evaluated before it, or with metrics.metrics.mode_calibration.temperature_steps=0)")
    one = min(range(len(temp["grid"])), key=lambda i: abs(temp["grid"][i] - 1.0))
    if abs(temp["grid"][one] - 1.0) > 1e-9:
        raise SystemExit(f"error: {folder / 'metrics.json'}: the temperature grid does not hold T = 1")
    return {"samples": res["samples"], "at_6s": res["metrics"].get("at_6s"), "ece": cal["ece"], "t": temp["fitted"],
            "at_edge": temp["at_edge"], "nll_1": temp["nll"][one], "nll_t": temp["nll_at_fitted"],
            "ece_t": temp["ece_at_fitted"]}


def row(label: str, runs: list[dict]) -> list[str]:
    edge = sum(r["at_edge"] for r in runs)
    three = [cell([r[k] for r in runs], 3) for k in ("ece", "nll_1", "nll_t", "ece_t")]
    t = cell([r["t"] for r in runs]) + (f" ({edge} at the grid's edge)" if edge else "")
    return [label, str(len(runs)), f"{runs[0]['samples']:,}", cell([r["at_6s"] for r in runs]), three[0], t, *three[1:]]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--group", action="append", required=True, help="LABEL=GLOB of evaluation folders")
    p.add_argument("--per-group", action="store_true", help="a row per groups/<name>/ of the evaluations too")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "mode_temperature")
    a = p.parse_args()
    rows, record = [], {}
    for label, folders in run_groups(a.group, need="metrics.json"):
        runs = [numbers(f) for f in folders]
        if len({r["samples"] for r in runs}) != 1:
            raise SystemExit(f"error: --group {label!r}: its evaluations scored different samples "
                             f"({sorted({r['samples'] for r in runs})}); one data and split a group")
        rows.append(row(label, runs))
        record[label] = {"runs": [str(f.name) for f in folders], "numbers": runs, "groups": {}}
        if a.per_group:
            names = sorted({g.name for f in folders for g in (f / "groups").glob("*")
                            if (g / "metrics.json").is_file()})
            for name in names:
                sub = [numbers(f / "groups" / name) for f in folders
                       if (f / "groups" / name / "metrics.json").is_file()]
                rows.append([f"… {name}", *row(label, sub)[1:]])
                record[label]["groups"][name] = sub
    head = ["scored on", "runs", "samples", "@6s (m)", "mode ECE (T = 1)", "T fitted there", "NLL at T = 1",
            "NLL at T", "ECE at T (same samples)"]
    command = "python research/mode_temperature.py " + " ".join(f'--group "{portable_group(g)}"' for g in a.group) \
        + (" --per-group" if a.per_group else "")
    text = write_table(a.out, "Mode temperature where the model is scored", command,
                       "Mean ± std over each row's evaluations; NLL: the mean negative log-likelihood of the "
                       "best-matching mode (the model's own distance) under softmax(logits / T); T fitted: the T of "
                       "least NLL on the 33-point grid 0.25–4.", head, rows, record)
    print(text)


if __name__ == "__main__":
    main()
