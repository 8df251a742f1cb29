"""The paper's five findings, each decided on a sweep's runs by one stated rule.

Rule: a comparison "row A is better than row B" on an error (m, lower is better) takes the paired
differences d_s = B_s − A_s over the seeds s both rows have — the same test split, so the pairing
removes what the split does to both — and their mean d̄ and standard error SE = sd(d) / √n. A is
better if d̄ > 2 SE, B is better if d̄ < −2 SE, and otherwise neither is shown to be. With fewer
than two shared seeds there is no SE, and nothing is shown. A finding *holds* when every comparison
it makes comes out its way, *does not hold* when one comes out the other way, and is
*inconclusive* otherwise (or when its rows are missing). Calibration compares each MTP row's mode
ECE with a threshold of 0.05 instead: mean + 2 SE below it holds, mean − 2 SE above it does not.

The findings (Cui et al., ICRA 2019, section V): (1) single-trajectory predictors (STP, UKF) are
worse at 6 s than MTP; (2) ME and MDN do no better than STP (mode collapse) and worse than MTP;
(3) MTP is best with M = 3; (4) the angle distance is better than the displacement distance on
turns; (5) MTP's mode probabilities are calibrated.
"""
from __future__ import annotations

import math

from mtp.reporting.runs import run_seed

ECE_THRESHOLD = 0.05
HOLDS, NOT, INCONCLUSIVE = "holds", "does not hold", "inconclusive"


def displacement(res: dict, horizon: str = "at_6s", part: str = "all") -> float | None:
    """An evaluation's displacement error (m) of the selected mode at ``horizon`` (at_1s, at_6s, ...) on ``part``."""
    return res["results"]["trajectory"]["errors"]["selected"][part]["displacement"].get(horizon)


def _disp_6s(res: dict, part: str = "all") -> float | None:
    return displacement(res, "at_6s", part)


def _ece(res: dict) -> float | None:
    return ((res.get("results") or {}).get("mode_calibration") or {}).get("ece")


def mean_std(values: list[float]) -> tuple[float, float]:
    """(mean, sample standard deviation) of one or more values; the deviation of one value is 0."""
    mean = sum(values) / len(values)
    return mean, (math.sqrt(sum((x - mean) ** 2 for x in values) / (len(values) - 1)) if len(values) > 1 else 0.0)


def mean_se(values: list[float]) -> tuple[float, float]:
    """(mean, standard error = sample sd / √n) of two or more values."""
    mean = sum(values) / len(values)
    return mean, math.sqrt(sum((x - mean) ** 2 for x in values) / (len(values) - 1)) / math.sqrt(len(values))


def paired(a: list[dict], b: list[dict], value=_disp_6s,
           pair=lambda x, y: y - x) -> tuple[float, float, int] | None:
    """(mean over shared seeds of ``pair(a's value, b's value)`` — b − a unless told — its standard
    error, n) or None without two shared seeds."""
    va, vb = ({run_seed(r): value(r) for r in rows} for rows in (a, b))
    seeds = sorted(s for s in set(va) & set(vb) if va[s] is not None and vb[s] is not None)
    if len(seeds) < 2:
        return None
    return *mean_se([pair(va[s], vb[s]) for s in seeds]), len(seeds)


def better(a: list[dict], b: list[dict], value=_disp_6s) -> tuple[str, str]:
    """('a' | 'b' | 'neither' | 'unknown', a short text) for "is a better than b" under the rule."""
    p = paired(a, b, value)
    if p is None:
        return "unknown", "fewer than 2 shared seeds"
    mean, se, n = p
    verdict = "a" if mean > 2 * se else "b" if mean < -2 * se else "neither"
    return verdict, f"{mean:+.2f} ± {se:.2f} m (n={n})"


def _combine(outcomes: list[str]) -> str:
    """Each outcome 'yes' (came out the finding's way), 'no' (the other way) or 'open'."""
    if not outcomes:
        return INCONCLUSIVE
    if "no" in outcomes:
        return NOT
    return HOLDS if all(o == "yes" for o in outcomes) else INCONCLUSIVE


def findings(rows: dict[str, list[dict]]) -> list[tuple[str, str, str]]:
    """(finding, verdict, the comparisons behind it) for the five findings, from label -> runs."""
    get = rows.get
    mtp = [label for label in rows if label.startswith("MTP-")]
    out = []

    # 1. Single-mode predictors are worse at 6 s than every MTP row.
    parts, outcomes = [], []
    for single in ("STP", "UKF"):
        for label in mtp if get(single) else []:
            v, text = better(rows[label], rows[single])
            outcomes.append({"a": "yes", "b": "no"}.get(v, "open"))
            parts.append(f"{single} − {label} @6s {text}")
    out.append(("1. Single-trajectory predictors (STP, UKF) are worse at 6 s than MTP", _combine(outcomes),
                "; ".join(parts) or "rows missing"))

    # 2. ME and MDN (M = 3) are no better than STP and worse than MTP-angle M = 3.
    parts, outcomes = [], []
    for label in ("ME M=3", "MDN M=3"):
        if get(label) and get("STP"):
            v, text = better(rows[label], rows["STP"])
            outcomes.append({"a": "no", "b": "yes", "neither": "yes"}.get(v, "open"))
            parts.append(f"STP − {label} {text}")
        if get(label) and get("MTP-angle M=3"):
            v, text = better(rows["MTP-angle M=3"], rows[label])
            outcomes.append({"a": "yes", "b": "no"}.get(v, "open"))
            parts.append(f"{label} − MTP-angle M=3 {text}")
        elif get(label):                                   # half the finding is not a verdict
            outcomes.append("open")
            parts.append(f"{label} − MTP-angle M=3: MTP-angle M=3 missing")
    out.append(("2. ME and MDN fall back to single-mode quality (no better than STP, worse than MTP)",
                _combine(outcomes), "; ".join(parts) or "rows missing"))

    # 3. MTP is best with M = 3, for each distance.
    parts, outcomes = [], []
    for dist in ("disp", "angle"):
        three = get(f"MTP-{dist} M=3")
        for m in (2, 4):
            other = get(f"MTP-{dist} M={m}")
            if three and other:
                v, text = better(three, other)
                outcomes.append({"a": "yes", "b": "no"}.get(v, "open"))
                parts.append(f"MTP-{dist} M={m} − M=3 {text}")
    out.append(("3. MTP is best with M = 3", _combine(outcomes), "; ".join(parts) or "rows missing"))

    # 4. The angle distance beats the displacement distance on turns (M = 3, left and right @6s).
    parts, outcomes = [], []
    if get("MTP-angle M=3") and get("MTP-disp M=3"):
        for turn in ("left", "right"):
            v, text = better(rows["MTP-angle M=3"], rows["MTP-disp M=3"], lambda r, t=turn: _disp_6s(r, t))
            outcomes.append({"a": "yes", "b": "no"}.get(v, "open"))
            parts.append(f"{turn}: disp − angle {text}")
    out.append(("4. The angle distance is better on turns (M = 3)", _combine(outcomes),
                "; ".join(parts) or "rows missing"))

    # 5. Calibration: every MTP row's mode ECE below the threshold.
    parts, outcomes = [], []
    for label in mtp:
        values = [v for v in (_ece(r) for r in rows[label]) if v is not None]
        if len(values) < 2:
            outcomes.append("open")
            parts.append(f"{label} ECE: {len(values)} seed(s)")
            continue
        mean, se = mean_se(values)
        outcomes.append("yes" if mean + 2 * se < ECE_THRESHOLD else "no" if mean - 2 * se > ECE_THRESHOLD else "open")
        parts.append(f"{label} ECE {mean:.3f} ± {se:.3f}")
    out.append((f"5. MTP's mode probabilities are calibrated (mode ECE < {ECE_THRESHOLD})", _combine(outcomes),
                "; ".join(parts) or "rows missing"))
    return out


def markdown(rows: dict[str, list[dict]]) -> list[str]:
    """The findings as Markdown lines: the rule, then one bullet per finding (no heading)."""
    lines = ["A row is better than another when the paired difference of their errors over the seeds both have "
             "(same test split) exceeds twice its standard error; a finding holds when all its comparisons come "
             f"out its way, does not hold when one comes out the other way, else it is inconclusive; calibration: "
             f"mode ECE against {ECE_THRESHOLD} by the same two standard errors (mtp.reporting.findings). "
             "Differences are in metres, @6s displacement of the selected mode, mean ± SE.", ""]
    for name, verdict, detail in findings(rows):
        lines += [f"- **{name} — {verdict}.** {detail}", ""]
    return lines
