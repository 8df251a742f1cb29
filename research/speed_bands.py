"""Where a model gains or loses against constant velocity, by the actor's speed at t.

    python research/speed_bands.py --group "INTERACTION val=<runs>/calib/interaction-val-seed*" \
        --group "nuScenes=<runs>/calib/nuscenes-seed*" [--out docs/results/speed_bands]

Every ``--group LABEL=GLOB`` names evaluation folders (``eval.py`` outputs, one checkpoint each, all on the same
samples). From each folder's ``samples.parquet`` (:mod:`mtp.evaluation.records`): per speed band of the actor at t
(``speed_band``: < 3, 3–8, 8–13, ≥ 13 m/s), the share of the samples, the selected mode's final error (``err_end``,
mean ± std over the group's folders), constant velocity's on the same samples (``cv_fde``) and their ratio (the
mean of each folder's). A model that learned slow traffic only loses to CV where the actors are faster than any it
saw. Writes ``table.md`` and ``results.json`` into ``--out``.
"""
import argparse
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import numpy as np  # noqa: E402

from mtp.evaluation.records import SPEED_BANDS, read_parquet, speed_band  # noqa: E402
from mtp.reporting.runs import cell, portable_group, run_groups, write_table  # noqa: E402

BANDS = [str(b) for b in speed_band(np.array([0.0, *SPEED_BANDS]))]     # the band names, slowest first


def bands(folder: Path) -> dict[str, dict]:
    """One evaluation's samples by speed band: {band: {samples, model, cv}} (mean final errors, m)."""
    path = folder / "samples.parquet"
    if not path.is_file():
        raise SystemExit(f"error: {path}: no samples.parquet (an evaluation folder of eval.py is expected)")
    t = read_parquet(path)
    out = {}
    for band in BANDS:
        sel = t["speed_band"] == band
        if sel.any():
            out[band] = {"samples": int(sel.sum()), "model": float(t["err_end"][sel].mean()),
                         "cv": float(t["cv_fde"][sel].mean())}
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--group", action="append", required=True, help="LABEL=GLOB of evaluation folders")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "speed_bands")
    a = p.parse_args()
    rows, record = [], {}
    for label, folders in run_groups(a.group, need="samples.parquet"):
        per = [bands(f) for f in folders]
        if len({json.dumps({b: v["samples"] for b, v in x.items()}, sort_keys=True) for x in per}) != 1:
            raise SystemExit(f"error: --group {label!r}: its evaluations scored different samples; one data and "
                             "split a group")
        total = sum(v["samples"] for v in per[0].values())
        record[label] = {"runs": [f.name for f in folders], "bands": per}
        for band in BANDS:
            if band not in per[0]:
                continue
            n = per[0][band]["samples"]
            rows.append([label, band, f"{n:,}", f"{100 * n / total:.0f}%", cell([x[band]["model"] for x in per]),
                         f"{per[0][band]['cv']:.2f}", cell([x[band]["model"] / x[band]["cv"] for x in per])])
    head = ["scored on", "speed at t", "samples", "share", "model @6s (m)", "CV @6s (m)", "model / CV"]
    command = "python research/speed_bands.py " + " ".join(f'--group "{portable_group(g)}"' for g in a.group)
    text = write_table(a.out, "Against constant velocity, by the actor's speed", command,
                       "The selected mode's final error, mean ± std over each row's evaluations; model / CV: the mean "
                       "of each evaluation's ratio.", head, rows, record)
    print(text)


if __name__ == "__main__":
    main()
