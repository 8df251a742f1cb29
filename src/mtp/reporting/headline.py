"""The headline results: one row per question, each the current answer with its seeds and where it is shown,
made from the result files under ``docs/results/`` (never typed by hand) and written into the README and
docs/RESULTS.md between ``<!-- headline -->`` and ``<!-- /headline -->``; the tables RESULTS.md quotes from result
files (``<!-- quote:NAME -->`` blocks, ``QUOTED``) are refreshed by the same command:

    python src/report.py headline [--into README.md --into docs/RESULTS.md] [--check]

``--check`` changes nothing and fails when a file's block differs from what the result files give (the test
suite runs it), so a number quoted in two docs cannot disagree with its table.

Each row reads one result file, as its table command wrote it:

- the paper's Table I on the built-in world: ``docs/results/seeds/report.md`` (``report.py <sweep>``);
- INTERACTION in the paper's metric: ``docs/results/interaction/other-rows/results.json`` (``report.py
  interaction``);
- INTERACTION's benchmark: ``docs/results/interpret/results.json`` (``report.py interpret``);
- transfer to the real sample sources: ``docs/results/real_transfer/results.json`` (``report.py transfer``).
"""
from __future__ import annotations

import argparse
import json
import os
import re
from pathlib import Path

from mtp.cli import REPO_ROOT
from mtp.data.store import atomic_write_text
from mtp.reporting.findings import mean_std
from mtp.reporting.report import fill_blocks

RESULTS = REPO_ROOT / "docs" / "RESULTS.md"
BEGIN, END = "<!-- headline -->", "<!-- /headline -->"
QUOTED = {  # a block of RESULTS.md that quotes a table of a result file: (file under docs/results, its heading)
    "interaction-table1": ("interaction/other-rows/table.md", "### Table I"),
    "interaction-table2": ("interaction/other-rows/table.md", "### Table II"),
    "interaction-modes": ("interaction/other-rows/table.md", "### Over the modes"),
    "interaction-preset": ("interaction/six-epochs/table.md", "### Table I"),
    "interaction-cosine": ("interaction/cosine-five-epochs/table.md", "### Table I"),
    "interpret-pooled": ("interpret/table.md", "## Pooled"),
    "interpret-locations": ("interpret/table.md", "## Per location"),
}
COMMANDS = {  # row -> the command that makes its table (RESULTS.md's copy shows it; the section has the trainings)
    "builtin": "report.py outputs/sweeps/table1_cpu_seeds",
    "interaction": "report.py interaction --root <dir> --group …",
    "interpret": "report.py interpret --group …",
    "transfer": "report.py transfer --group …",
}
SECTIONS = {  # row -> the heading of docs/RESULTS.md that gives the answer in full
    "builtin": "The paper's tables on the built-in world",
    "interaction": "INTERACTION in the paper's terms",
    "interpret": "INTERACTION's benchmark",
    "transfer": "Transfer to real driving it never saw",
}


def anchor(heading: str) -> str:
    """GitHub's anchor of a Markdown heading."""
    return "#" + re.sub(r"[^\w\- ]", "", heading.lower()).replace(" ", "-")


def markdown_rows(text: str, heading: str) -> dict[str, list[str]]:
    """The rows of the first Markdown table after the line that starts with ``heading``: {first cell: cells}."""
    rows = [[c.strip() for c in line.strip().strip("|").split("|")] for line in table_text(text, heading).splitlines()]
    return {cells[0]: cells for cells in rows}


def _cell(values: list[float], digits: int = 2) -> str:
    mu, sd = mean_std(values)
    return f"{mu:.{digits}f}" if len(values) == 1 else f"{mu:.{digits}f} ± {sd:.{digits}f}"


def builtin_row(root: Path) -> dict:
    path = root / "seeds" / "report.md"
    rows = markdown_rows(path.read_text(), "## Table I")
    head = rows["Method"]
    col = head.index("Displacement @6s")

    def row(prefix):
        label = next(k for k in rows if k.startswith(prefix))
        return rows[label][col], re.search(r"n=(\d+)", label).group(1)
    angle, n = row("MTP-angle M=3")
    disp, _ = row("MTP-disp M=3")
    ukf = row("UKF")[0].split(" ")[0]
    return {"question": "The paper's Table I on the built-in world (@6s, m)", "seeds": n, "section": "builtin",
            "short": f"MTP-angle M = 3: **{angle}** (UKF {ukf})",
            "full": f"MTP-angle M = 3: **{angle}**; MTP-disp M = 3: {disp}; UKF {ukf}"}


# experiment=interaction as shipped: its table under docs/results and its row there
PRESET_TABLE, PRESET = "interaction/cosine-five-epochs", "MTP-angle M=3, cosine 5 epochs"


def interaction_row(root: Path) -> dict:
    scope = json.loads((root / "interaction" / "other-rows" / "results.json").read_text())["scopes"]["all"]
    ukf = scope["UKF"][0]["metrics"]["at_6s"]

    def at6(rows, label):
        xs = [r["metrics"]["at_6s"] for r in rows[label]]
        return _cell(xs), f"{sum(xs) / len(xs) / ukf:.2f}× the UKF", len(xs)
    angle, ratio, n = at6(scope, "MTP-angle M=3")
    disp, disp_ratio, _ = at6(scope, "MTP-disp M=3")
    shipped = root / PRESET_TABLE / "results.json"
    if shipped.is_file():    # the preset's own length, beside the 2-epoch rows of the other table
        preset, preset_ratio, m = at6(json.loads(shipped.read_text())["scopes"]["all"], PRESET)
        return {"question": "INTERACTION's test recordings, the paper's metric (@6s)", "seeds": f"{m}, {n}, {n}",
                "short_seeds": str(m), "section": "interaction",
                "short": f"MTP-angle M = 3: **{preset_ratio}** ({preset} m)",
                "full": f"MTP-angle M = 3, 5 epochs of a cosine (the preset): **{preset} m ({preset_ratio})**; "
                        f"at 2 epochs {angle} m ({ratio}); MTP-disp M = 3, 2 epochs: {disp} m ({disp_ratio}); "
                        f"UKF {ukf:.2f} m"}
    return {"question": "INTERACTION's test recordings, the paper's metric (@6s)", "seeds": str(n),
            "section": "interaction", "short": f"MTP-angle M = 3: **{ratio}** ({angle} m)",
            "full": f"MTP-angle M = 3: **{angle} m ({ratio})**; MTP-disp M = 3: {disp} m ({disp_ratio}); "
                    f"UKF {ukf:.2f} m"}


def interpret_row(root: Path) -> dict:
    from mtp.reporting.interpret import PUBLISHED

    scope = json.loads((root / "interpret" / "results.json").read_text())["scopes"]["all"]
    rows, seeds = [], []
    for i, label in enumerate(k for k in scope if k.startswith("MTP-")):
        runs = scope[label]
        cells = " / ".join(_cell([r[f"interpret_{k}_6"] for r in runs]) for k in ("min_ade", "min_fde", "miss_rate"))
        rows.append(f"{label}: **{cells}**" if i == 0 else f"{label}: {cells}")
        seeds.append(str(len(runs)))
    first = next(k for k in scope if k.startswith("MTP-"))
    fde = _cell([r["interpret_min_fde_6"] for r in scope[first]])
    name, pub_ade, pub_fde, _ = PUBLISHED[0]
    tnt = name.split(" (")[0]
    return {"question": "INTERACTION's benchmark (INTERPRET, K = 6)", "seeds": ", ".join(seeds), "section": "interpret",
            "short_seeds": seeds[0],
            "short": f"{first}: minFDE₆ **{fde} m** ({tnt}, published: {pub_fde:.2f})",
            "full": "minADE₆ / minFDE₆ (m) / MR₆: " + "; ".join(rows)
                    + f"; {tnt} (published) {pub_ade:.2f} / {pub_fde:.2f}"}


def transfer_row(root: Path) -> dict:
    sources = json.loads((root / "real_transfer" / "results.json").read_text())["sources"]
    names = {"av2": "AV2", "waymo": "WOMD", "scenarionet": "nuScenes"}
    parts, n, beaten = [], 0, 0
    for key, short in names.items():
        res = sources[key]
        runs = res["groups"]["ours: the preset"]
        n = len(runs)
        mine = [r["metrics"]["at_6s"] for r in runs]
        cv = res["baselines"]["CV"]["metrics"]["at_6s"]
        beaten += all(x < cv for x in mine)
        parts.append(f"{short} **{_cell(mine)}** (CV {cv:.2f})")
    return {"question": "Real driving it never saw: `experiment=real_transfer` (@6s)", "seeds": str(n),
            "section": "transfer", "short": f"better than CV on **{beaten} of {len(names)}** real sources, every seed",
            "full": "; ".join(parts) + " m"}


ROWS = (builtin_row, interaction_row, interpret_row, transfer_row)


def table(root: Path, link: str) -> str:
    """The headline table, each row linking to its section of docs/RESULTS.md through ``link`` (the path of
    RESULTS.md from the file it goes into): one number per question there; inside RESULTS.md (``link`` "") the
    rows' other numbers too, and a column naming each table's command."""
    here = link == ""
    lines = ["| question | current answer | seeds | in full |" + (" made by |" if here else ""),
             "|---|---|---:|---|" + ("---|" if here else "")]
    for make in ROWS:
        row = make(root)
        section = row["section"]
        seeds = row["seeds"] if here else row.get("short_seeds", row["seeds"])
        lines.append(f"| {row['question']} | {row['full' if here else 'short']} | {seeds} | "
                     f"[{SECTIONS[section]}]({link}{anchor(SECTIONS[section])}) |"
                     + (f" `{COMMANDS[section]}` |" if here else ""))
    return "\n".join(lines)


def table_text(text: str, heading: str) -> str:
    """The first Markdown table after the line that starts with ``heading``, as it stands."""
    lines = text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.startswith(heading)), None)
    if start is None:
        raise ValueError(f"no heading '{heading}'")
    rows = []
    for line in lines[start + 1:]:
        if line.startswith("|"):
            rows.append(line)
        elif rows:
            break
    return "\n".join(rows)


def quoted(text: str, root: Path, where="") -> str:
    """``text`` with every ``<!-- quote:NAME -->`` … ``<!-- /quote:NAME -->`` block (``QUOTED``) holding its
    result file's table as that file has it now."""
    names = set(re.findall(r"<!-- quote:([\w-]+) -->", text))
    tables = {name: table_text((root / file).read_text(), heading) for name, (file, heading) in QUOTED.items()
              if name in names}
    return fill_blocks(text, "quote", {**dict.fromkeys(QUOTED, ""), **tables}, where, pad="\n")[0]


def block(path: Path, root: Path) -> str:
    link = "" if path.resolve() == RESULTS.resolve() else os.path.relpath(RESULTS, path.resolve().parent)
    return f"{BEGIN}\n{table(root, link)}\n{END}"


def refresh(path: Path, root: Path, check: bool) -> bool:
    """Put the headline block into ``path`` (between its markers); with ``check`` only say whether it is current."""
    text = path.read_text()
    if BEGIN not in text or END not in text:
        raise SystemExit(f"error: {path}: no {BEGIN} ... {END} block to write the headline table into")
    a, b = text.index(BEGIN), text.index(END) + len(END)
    new = quoted(text[:a] + block(path, root) + text[b:], root, path)
    if new == text:
        return True
    if not check:
        atomic_write_text(path, new)
    return False


def add_arguments(p: argparse.ArgumentParser) -> None:
    """``report.py headline``'s options."""
    p.add_argument("--into", action="append", type=Path, default=[],
                   help="a Markdown file with a headline block (default: README.md and docs/RESULTS.md)")
    p.add_argument("--results", type=Path, default=REPO_ROOT / "docs" / "results", help="the result files' folder")
    p.add_argument("--check", action="store_true", help="change nothing; fail if a block is not current")


def run(a: argparse.Namespace) -> str:
    files = a.into or [REPO_ROOT / "README.md", RESULTS]
    stale = [str(p) for p in files if not refresh(p, a.results, a.check)]
    if a.check and stale:
        raise SystemExit(f"error: {', '.join(stale)}: the headline table differs from the result files; "
                         "run python src/report.py headline")
    return table(a.results, "") + "\n\n" + (f"updated: {', '.join(stale)}" if stale else "current: " + ", ".join(
        str(p) for p in files))
