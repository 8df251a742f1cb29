"""The paper's Table I (displacement / along-track / cross-track × @1s / @6s / average) and
Table II (displacement @6s per maneuver) as Markdown, from evaluation results
(:func:`mtp.evaluation.evaluate`'s ``metrics.json``)."""
from __future__ import annotations

from mtp.metrics import ERROR_KINDS, MANEUVERS

KIND_TITLES = {"displacement": "Displacement", "along": "Along-track", "cross": "Cross-track"}
HORIZONS = (("at_1s", "@1s"), ("at_6s", "@6s"), ("average", "Avg"))


def model_label(config: dict) -> str:
    """A table row name from a run config: ``UKF``, ``CV``, ``STP``, ``ME M=3``, ``MTP-angle M=3``…"""
    target = (config.get("model") or {}).get("_target_", "")
    if target.endswith("ConstantVelocity"):
        return "CV"
    if target.endswith("CTRA"):
        return "UKF"
    loss = config.get("loss") or {}
    name = loss.get("_target_", "").rsplit(".", 1)[-1]
    if name == "MTPLoss":
        dist = (loss.get("distance") or {}).get("_target_", "")
        name = "MTP-angle" if dist.endswith("AngleDistance") else "MTP-disp"
    else:
        name = {"MixtureOfExpertsLoss": "ME", "MDNLoss": "MDN"}.get(name, name or "model")
    modes = int(config.get("modes", 1))
    return "STP" if modes == 1 else f"{name} M={modes}"


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def _row(cells) -> str:
    return "| " + " | ".join(cells) + " |"


def table1(rows: list[tuple[str, dict]], selection: str = "selected") -> str:
    """One row per (label, result): every error kind at @1s, @6s and averaged over the horizon (m)."""
    head = ["Method"] + [f"{KIND_TITLES[k]} {h}" for k in ERROR_KINDS for _, h in HORIZONS]
    lines = [_row(head), _row(["---"] + ["---:"] * (len(head) - 1))]
    for label, res in rows:
        err = res["errors"][selection]["all"]
        lines.append(_row([label] + [_fmt(err[k].get(key)) for k in ERROR_KINDS for key, _ in HORIZONS]))
    return "\n".join(lines)


def table2(rows: list[tuple[str, dict]], selection: str = "selected") -> str:
    """One row per (label, result): displacement @6s (m) per maneuver slice and overall; the
    header gives each slice's share of the samples (of the first result)."""
    slices = rows[0][1]["slices"] if rows else {}
    head = ["Method"] + [f"{m.capitalize()} ({100 * slices[m]['share']:.1f}%)" if slices else m for m in MANEUVERS]
    head.append("All")
    lines = [_row(head), _row(["---"] + ["---:"] * (len(head) - 1))]
    for label, res in rows:
        err = res["errors"][selection]
        cells = [_fmt(err[m]["displacement"].get("at_6s")) if res["slices"][m]["samples"] else "—" for m in MANEUVERS]
        lines.append(_row([label] + cells + [_fmt(err["all"]["displacement"].get("at_6s"))]))
    return "\n".join(lines)
