"""A sweep's runs (:mod:`mtp.reporting.runs`) into the paper's tables (Markdown and LaTeX, with the
published numbers beside ours) and its figures (:mod:`mtp.reporting.figures`).

Rows are ordered by their config's ``report.order`` (the paper's Table I order for ``conf/method``);
Table II holds the rows with ``report.table2`` (the paper's: the MTP rows, plus LF).
"""
from __future__ import annotations

import logging
from pathlib import Path

from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import markdown, table1_cells, table2_cells
from mtp.reporting import paper
from mtp.reporting.findings import markdown as findings_markdown
from mtp.reporting.runs import by_row, collect, report_settings

log = logging.getLogger(__name__)


def _lf_notes(rows) -> list[str]:
    """A line per lane-following row: how many actors had a candidate lane, and who predicted the rest."""
    out = []
    for label, res in rows:
        lf = res.get("lane_following")
        if lf:
            n = lf["with_candidates"] + lf["without_candidates"]
            out += [f"*{label}*: {lf['with_candidates']} of {n} test samples had a candidate lane "
                    f"({lf['candidates'] / max(lf['with_candidates'], 1):.2f} candidates on average, one mode each, "
                    f"lane scores as probabilities); the other {lf['without_candidates']} were predicted by "
                    f"{res['model']['fallback']}.", ""]
    return out


def latex(head, cells, caption: str) -> str:
    cols = "l" + "r" * (len(head) - 1)
    esc = lambda s: s.replace("%", r"\%").replace("_", r"\_").replace("±", r"$\pm$")  # noqa: E731
    body = [" & ".join(esc(h) for h in head) + r" \\", r"\hline"]
    body += [" & ".join(esc(c) for c in line) + r" \\" for line in cells]
    return "\n".join([r"\begin{table}[t]", r"\centering", f"\\caption{{{caption}}}", f"\\begin{{tabular}}{{{cols}}}",
                      *body, r"\end{tabular}", r"\end{table}"])


def write_report(sweep_dir: Path, out_dir: Path | None = None, figures: bool = True) -> Path:
    """Write ``report.md``, ``table1.tex``, ``table2.tex`` and the figures into ``out_dir``
    (default: the sweep folder). Returns the Markdown path."""
    runs = collect(sweep_dir)
    out_dir = Path(out_dir or sweep_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    grouped = by_row(runs)                                  # the seeds of a row together
    rows = [(label, results[0], paths[0]) for label, results, paths in grouped]   # figures: each row's first seed
    plain = [(label, res) for label, res, _ in rows]
    seeds = [(label, results) for label, results, _ in grouped]
    second = [(label, res) for label, res in seeds if report_settings(res[0])["table2"]] or seeds
    t1, t2 = table1_cells(seeds, paper.TABLE1), table2_cells(second, paper.TABLE2)
    first = rows[0][1]
    atomic_write_text(out_dir / "table1.tex", latex(*t1, "Prediction errors (m): ours, then the paper's published"))
    atomic_write_text(out_dir / "table2.tex", latex(*t2, "Displacement @6s (m) per maneuver: ours, then the paper's"))
    n_seeds = sorted({len(results) for _, results, _ in grouped})
    spread = ("" if n_seeds == [1] else " Rows with several runs (seeds) show mean ± standard deviation over them, "
              "n per row in its label; the calibration figure pools them, the trajectory figures use each row's "
              "first seed.")
    lines = [f"# Report: {Path(sweep_dir).name}", "",
             f"{len(runs)} runs, {len(rows)} rows, on {first['dataset']['name']} {first['split']} "
             f"({first['samples']} samples).{spread} "
             "Columns marked *paper* are the numbers Cui et al. (ICRA 2019) published for their own data "
             "(7.8M samples of Uber ATG driving logs), transcribed from the paper; they are for orientation, not "
             "a like-for-like comparison.", "", "## Table I — errors (m) of the paper's selected mode", "",
             markdown(*t1), "", *_lf_notes(plain), "## Table II — displacement @6s (m) per maneuver", "", markdown(*t2), "",
             *findings_markdown(dict(seeds))]
    if figures:
        from mtp.reporting.figures import (
            calibration_figure,
            lane_following_figure,
            mode_count_figure,
            multimodal_figure,
        )

        lines += ["## Figures", ""]
        from mtp.reporting.figures import error_vs_modes_figure

        try:
            made = error_vs_modes_figure(grouped, out_dir / "error_vs_modes.png")
            lines += ["### Error against M", "", "![Error against M](error_vs_modes.png)", "", made, ""]
        except FileNotFoundError as e:
            log.warning("error_vs_modes.png skipped: %s", e)
        for name, title, make in (("calibration.png", "Calibration", lambda _, path: calibration_figure(grouped, path)),
                                  ("mode_count.png", "Outputs of M = 1…4 on one scene", mode_count_figure),
                                  ("two_vs_one_mode.png", "Two modes vs one, at T and T + 3 s", multimodal_figure),
                                  ("lane_following.png", "Lane following: one actor, two candidate lanes",
                                   lane_following_figure)):
            try:
                made = make(rows, out_dir / name)
            except FileNotFoundError as e:  # a figure whose runs or checkpoints are missing is skipped, said
                log.warning("%s skipped: %s", name, e)
                lines += [f"*{title}: skipped — {e}*", ""]
                continue
            lines += [f"### {title}", "", f"![{title}]({name})", "", made, ""]
    path = out_dir / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
