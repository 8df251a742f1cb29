"""A sweep's runs: each run folder's ``metrics.json``, and how the run's config asks to be shown.

A sweep folder holds one folder per run with the ``metrics.json`` of
:func:`mtp.evaluation.evaluate_model` (``outputs/sweeps/<sweep>/<row>/``, or one per row and seed,
``<row>-seed<k>/``: runs of one label with different seeds are one row of the report). The row label and the
``report`` settings come from the run config saved there (``label``; ``report.order``,
``report.table2``, ``report.figures``: ``conf/train.yaml``, set per row by ``conf/method/*.yaml``).
"""
from __future__ import annotations

import glob
import json
import statistics
from pathlib import Path

from mtp.data.store import atomic_write_text
from mtp.evaluation.tables import markdown

DEFAULT_REPORT = {"order": 100, "table2": True, "figures": 1}


def report_settings(res: dict) -> dict:
    """The ``report`` settings of an evaluation's run config (defaults where absent)."""
    return {**DEFAULT_REPORT, **((res.get("config") or {}).get("report") or {})}


def collect(sweep_dir: Path) -> list[tuple[str, dict, Path]]:
    """(label, metrics.json content, run folder) per finished run, ordered by ``report.order``
    then label."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise FileNotFoundError(f"{sweep_dir}: no such sweep folder")
    rows = []
    for path in sorted(sweep_dir.glob("*/metrics.json")):
        try:
            res = json.loads(path.read_text())
            label = res["model"]["label"]
            res["results"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not an evaluation metrics.json (no {e})") from e
        rows.append((label, res, path.parent))
    if not rows:
        raise FileNotFoundError(f"{sweep_dir}: no */metrics.json (has the sweep finished a run?)")
    keys = [(r[0], run_seed(r[1])) for r in rows]
    dup = sorted({f"{label} (seed {seed})" for label, seed in keys if keys.count((label, seed)) > 1})
    if dup:
        raise ValueError(f"{sweep_dir}: several runs are labelled {dup} with the same seed; report one sweep at a time")
    return sorted(rows, key=lambda r: (report_settings(r[1])["order"], r[0], run_seed(r[1])))


def run_seed(res: dict) -> int:
    """The training seed of an evaluation's run (0 where the config does not say)."""
    return int((res.get("config") or {}).get("seed") or 0)


def by_row(rows: list[tuple[str, dict, Path]]) -> list[tuple[str, list[dict], list[Path]]]:
    """``collect``'s runs grouped by label (the seeds of one row together, in seed order), rows in
    report order."""
    out: dict[str, tuple[list, list]] = {}
    for label, res, path in rows:
        out.setdefault(label, ([], []))
        out[label][0].append(res)
        out[label][1].append(path)
    return [(label, results, paths) for label, (results, paths) in out.items()]


def write_page(out_dir: Path, stem: str, lines: list[str], draw=None, caption: str = "") -> Path:
    """``<out_dir>/<stem>.md`` from ``lines``; with ``draw`` (a function of a path) also
    ``<stem>.png``, linked at the end of the page. Returns the Markdown file's path."""
    out_dir = Path(out_dir)
    if draw is not None:
        draw(out_dir / f"{stem}.png")
        lines = [*lines, f"![{caption}]({stem}.png)", ""]
    path = out_dir / f"{stem}.md"
    atomic_write_text(path, "\n".join(lines))
    return path


def write_table(out: Path, title: str, command: str, note: str, head: list[str], rows: list[list[str]],
                record: dict) -> str:
    """A study's ``<out>/table.md`` — ``# title``, "Made by `command`." and ``note``, the table of ``head`` and
    ``rows`` — and its numbers, ``record``, as ``<out>/results.json``; returns the page."""
    text = "\n".join([f"# {title}", "", f"Made by `{command}`. {note}", "", markdown(head, rows), ""])
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "table.md", text)
    atomic_write_text(out / "results.json", json.dumps(record, indent=1, sort_keys=True))
    return text


def finished(run: Path) -> bool:
    """Whether a run's training ended (its ``train_metrics.json`` says ``complete``)."""
    try:
        return bool(json.loads((Path(run) / "train_metrics.json").read_text()).get("complete"))
    except (OSError, ValueError, AttributeError):
        return False


def cell(values: list, digits: int = 2) -> str:
    """A table cell of one row's values (its runs' numbers; None: not measured): the value, mean ± std (sample
    standard deviation) over several, "—" for none."""
    xs = [v for v in values if v is not None]
    if not xs:
        return "—"
    if len(xs) == 1:
        return f"{xs[0]:.{digits}f}"
    return f"{statistics.mean(xs):.{digits}f} ± {statistics.stdev(xs):.{digits}f}"


def portable_group(spec: str) -> str:
    """A ``--group LABEL=GLOB`` as the docs show it: an absolute glob's folders as ``<runs>/<last part>``
    (``MTP=/data/me/runs/x-seed*`` -> ``MTP=<runs>/x-seed*``); the docs name no machine's paths."""
    label, sep, pattern = spec.rpartition("=")
    if sep and pattern.startswith("/"):
        return f"{label}=<runs>/{Path(pattern).name}"
    return spec


def portable_arg(arg: str) -> str:
    """An override ``key=/absolute/path`` as ``key=<dir>``; anything else as it is."""
    key, sep, value = arg.partition("=")
    return f"{key}=<dir>" if sep and value.startswith("/") else arg


def publish_study(script: str, argv: list[str], note: str, lines: list[str], out: str | None = None,
                  hide: str | None = None) -> str:
    """A study's markdown: the command that made it (``python <script> <argv>``, ``hide`` — a folder of the user's —
    shown as ``<dir>``), the machine (:func:`mtp.hardware.describe_cpu`), ``note`` and the table's ``lines``;
    written to ``out`` (atomically) when given, printed, and returned."""
    from mtp.hardware import describe_cpu

    args = " ".join("<dir>" if hide and arg == hide else arg for arg in argv)
    text = f"`python {script} {args}` ({describe_cpu()}); {note}\n\n" + "\n".join(lines) + "\n"
    if out:
        atomic_write_text(Path(out), text)
    print(text)
    return text


def run_groups(specs: list[str], *, need: str | None = None, trained: bool = False) -> list[tuple[str, list[Path]]]:
    """The tables' ``--group LABEL=GLOB`` arguments: ``[(label, run folders)]`` in the order given, each label's
    folders sorted; a label given twice is one group. LABEL may hold "=" (``MTP-angle M=3=outputs/x-seed*``: the
    glob is what follows the last "="). ``need``: a path every run folder holds (``metrics.json``,
    ``checkpoints/last.ckpt``; folders without it are not runs); ``trained``: every run's training has ended
    (:func:`finished`). A spec that is not LABEL=GLOB, matches no run, or names an unfinished one is a one-line
    error naming it."""
    groups: dict[str, list[Path]] = {}
    for spec in specs:
        label, sep, pattern = spec.rpartition("=")
        runs = sorted(Path(r) for r in glob.glob(pattern)
                      if Path(r).is_dir() and (need is None or (Path(r) / need).exists()))
        if not sep or not label or not runs:
            raise SystemExit(f"error: --group {spec!r}: expected LABEL=GLOB matching run folders"
                             + (f" with {need}" if need else "") + ", found none")
        unfinished = [str(r) for r in runs if trained and not finished(r)]
        if unfinished:
            raise SystemExit(f"error: --group {label!r}: {', '.join(unfinished)} has not finished training "
                             "(no train_metrics.json with complete: true); wait for it or narrow the glob")
        groups.setdefault(label, []).extend(r for r in runs if r not in groups.get(label, []))
    return list(groups.items())
