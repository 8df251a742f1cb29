"""A sweep's runs (:mod:`mtp.reporting.runs`) into the paper's tables (Markdown and LaTeX, with the
published numbers beside ours) and its figures (:mod:`mtp.reporting.figures`).

Rows are ordered by their config's ``report.order`` (the paper's Table I order for ``conf/method``);
Table II holds the rows with ``report.table2`` (the paper's: the MTP rows, plus LF).
"""
from __future__ import annotations

import logging
import re
from pathlib import Path

from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import difficulty_table, markdown, table1_cells, table2_cells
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


SECTIONS = ("summary", "table1", "table2", "findings")   # what --into can splice into a document


def fill_blocks(text: str, kind: str, sections: dict[str, str], where, pad: str = "\n\n") -> tuple[str, list[str]]:
    """``text`` with the body of every ``<!-- KIND:NAME -->`` … ``<!-- /KIND:NAME -->`` block replaced by
    ``sections[NAME]`` (between ``pad``s), and the names replaced. A block without its end or an unknown NAME
    is a one-line ``ValueError`` naming ``where`` and the marker."""
    begin = re.compile(rf"<!-- {kind}:([\w-]+) -->")
    out, pos, done = [], 0, []
    for m in begin.finditer(text):
        if m.start() < pos:
            continue                                    # a begin marker inside a replaced block
        name = m.group(1)
        if name not in sections:
            raise ValueError(f"{where}: <!-- {kind}:{name} --> names no {kind} section (one of {', '.join(sections)})")
        end = text.find(f"<!-- /{kind}:{name} -->", m.end())
        if end < 0:
            raise ValueError(f"{where}: <!-- {kind}:{name} --> has no <!-- /{kind}:{name} --> after it")
        out += [text[pos:m.end()], pad, sections[name].strip("\n"), pad]
        pos = end
        done.append(name)
    return "".join(out) + text[pos:], done


def splice(target: Path, sections: dict[str, str], write: bool = True) -> list[str]:
    """Replace the body of every ``<!-- report:NAME -->`` … ``<!-- /report:NAME -->`` block of the
    Markdown file ``target`` with ``sections[NAME]`` (the report's text, unedited), atomically.
    Returns the names replaced; a file without a block, a block without its end or an unknown NAME
    is a one-line ``ValueError`` naming the file and the marker. ``write=False`` only checks."""
    target = Path(target)
    if not target.is_file():
        raise FileNotFoundError(f"{target}: no such file to splice the report into")
    new, done = fill_blocks(target.read_text(), "report", sections, target)
    if not done:
        raise ValueError(f"{target}: no <!-- report:NAME --> ... <!-- /report:NAME --> block to fill "
                         f"(NAME one of {', '.join(sections)})")
    if write:
        atomic_write_text(target, new)
    return done


def write_report(sweep_dir: Path, out_dir: Path | None = None, figures: bool = True,
                 into: Path | None = None) -> Path:
    """Write ``report.md``, ``table1.tex``, ``table2.tex`` and the figures into ``out_dir``
    (default: the sweep folder); with ``into``, also splice its summary, tables and findings into
    that Markdown file's ``<!-- report:NAME -->`` blocks (:func:`splice`). Returns the report's path."""
    if into is not None:
        splice(into, dict.fromkeys(SECTIONS, ""), write=False)   # a bad target fails before the work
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
    sections = {
        "summary": f"{len(runs)} run{'s' * (len(runs) != 1)}, {len(rows)} row{'s' * (len(rows) != 1)}, on "
        f"{first['dataset']['name']} {first['split']} "
                   f"({first['samples']} samples).{spread} "
                   "Columns marked *paper* are the numbers Cui et al. (ICRA 2019) published for their own data "
                   "(7.8M samples of Uber ATG driving logs), transcribed from the paper; they are for orientation, "
                   "not a like-for-like comparison.",
        "table1": "\n".join([markdown(*t1), "", *_lf_notes(plain)]),
        "table2": markdown(*t2),
        "findings": "\n".join(findings_markdown(dict(seeds))),
    }
    lines = [f"# Report: {Path(sweep_dir).name}", "", sections["summary"], "",
             "## Table I — errors (m) of the paper's selected mode", "", sections["table1"], "",
             "## Table II — displacement @6s (m) per maneuver", "", sections["table2"], "",
             "## The paper's findings, by rule", "", sections["findings"]]
    difficulty = difficulty_table(plain)
    if difficulty:   # each row's first seed, by how badly constant velocity does (docs/EVALUATION.md)
        lines += ["", "## Difficulty slices — FDE (m) of the selected mode / of constant velocity, by CV's final error",
                  "", difficulty]
    if figures:
        from mtp.reporting.figures import (
            calibration_figure,
            error_vs_modes_figure,
            lane_following_figure,
            mode_count_figure,
            multimodal_figure,
        )

        lines += ["## Figures", ""]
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
    if into is not None:
        log.info("spliced into %s: %s", into, ", ".join(splice(into, sections)))
    return path
