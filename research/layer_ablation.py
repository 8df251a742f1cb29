"""Which raster layers a model leans on: the same checkpoints scored on rasters drawn without one layer at a time
(``src/eval.py ablate=[<layer>]``, :data:`mtp.data.raster.LAYERS`), per evaluated data; and which of its state
fields (``state.acceleration``, ``state.heading_rate``: set to 0, :mod:`mtp.evaluation.ablation`). ``a+b`` leaves
both out in one evaluation.

    python research/layer_ablation.py --ckpt <run>/checkpoints/<file>.ckpt [--ckpt ...] \
        --on "interaction=data=interaction data.root=<dir> data.samples.stride=50 split=test" \
        --on "av2=data=av2 data.root=../shared/data/av2-forecasting split=all" [...] \
        [--ablate drivable crosswalks lanes lane_direction actors history target state.acceleration ...] \
        [--eval-arg paths.data_dir=<shards>] [--runs outputs/layer_ablation] [--out docs/results/layer_ablation]

Every checkpoint is evaluated on every ``--on`` (``NAME=<eval.py overrides>``) with every layer left out and with
none (``full``), each into ``--runs/<run>/<on>/<ablation>/`` (an evaluation already there is read, not made again,
so an interrupted study goes on where it stopped). The table holds, per data and ablation, the selected mode's error
at 1 s and at the last step (@1s, @6s, m) as mean ± std over the checkpoints, the mean of each checkpoint's @6s ratio
to its own ``full`` score (how much worse the model is without the layer: 1.00 = it does not use it), and the
mode ECE.
Writes ``results.json`` (every evaluation's numbers) and ``table.md`` into ``--out``. The held-out INTERACTION
locations are never named here: ``--on`` is the user's, and the study is meant for data the checkpoints were
tested on (their test recordings) and the other sources' sample scenes.
"""
import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from mtp.data.raster import LAYERS  # noqa: E402
from mtp.data.store import atomic_write_text  # noqa: E402
from mtp.evaluation.ablation import ABLATABLE_STATE  # noqa: E402
from mtp.hardware import describe_cpu  # noqa: E402
from mtp.reporting.runs import portable_arg  # noqa: E402

DEFAULT_ABLATIONS = ("drivable", "crosswalks", "lanes", "lane_direction", "actors", "history", "target")
CHOICES = (*LAYERS, *(f"state.{f}" for f in ABLATABLE_STATE))


def ablation_name(text: str) -> str:
    """``--ablate``'s item: one of :data:`CHOICES`, or several joined by ``+`` (left out together)."""
    parts = text.split("+")
    bad = [x for x in parts if x not in CHOICES]
    if bad:
        raise argparse.ArgumentTypeError(f"{'+'.join(bad)}: not a raster layer or state field ({', '.join(CHOICES)})")
    return text


def parse_on(text: str) -> tuple[str, list[str]]:
    """``NAME=<overrides>`` -> (NAME, [override, ...])."""
    name, sep, rest = text.partition("=")
    if not sep or not name or not rest.strip():
        raise SystemExit(f"--on {text!r}: expected NAME=<eval.py overrides>, e.g. av2=data=av2 split=all")
    return name, rest.split()


def evaluate(ckpt: Path, on: list[str], ablation: str, out: Path, extra: list[str]) -> dict:
    """The metrics.json of ``ckpt`` on ``on`` without ``ablation`` (``full``: every layer), made if missing."""
    record = out / "metrics.json"
    if not record.exists():
        cmd = [sys.executable, str(ROOT / "src" / "eval.py"), f"ckpt_path={ckpt}", *on, *extra,
               f"ablate=[{'' if ablation == 'full' else ablation.replace('+', ',')}]", "evaluation.report.html=false",
               "evaluation.report.samples=false", "evaluation.progress=false", f"hydra.run.dir={out}"]
        done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if done.returncode or not record.exists():
            tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
            raise SystemExit(f"{out}: eval.py failed ({done.returncode}): {tail[0]}")
    return json.loads(record.read_text())


def ablation_table(records: list[dict], ablations: list[str]) -> tuple[str, dict]:
    """Records ``{run, on, ablation, at_6s, mode_ece, samples}`` -> (markdown, summary ``{on: {ablation: {...}}}``).

    The ratio of an ablation is the mean over runs of its @6s over the same run's ``full`` @6s."""
    summary: dict = {}
    ons = list(dict.fromkeys(r["on"] for r in records))
    lines = ["| data | left out | runs | samples | @1s (m) | @6s (m) | × every layer | mode ECE |",
             "|---|---|---:|---:|---:|---:|---:|---:|"]
    for on in ons:
        full = {r["run"]: r["at_6s"] for r in records if r["on"] == on and r["ablation"] == "full"}
        for ablation in ["full", *ablations]:
            rows = [r for r in records if r["on"] == on and r["ablation"] == ablation]
            if not rows:
                continue
            errs = [r["at_6s"] for r in rows]
            ratios = [r["at_6s"] / full[r["run"]] for r in rows if full.get(r["run"])]
            eces = [r["mode_ece"] for r in rows if r.get("mode_ece") is not None]
            ones = [r["at_1s"] for r in rows if r.get("at_1s") is not None]
            cell = {"runs": len(rows), "samples": rows[0]["samples"], "at_6s": statistics.mean(errs),
                    "at_1s": statistics.mean(ones) if ones else None,
                    "at_6s_std": statistics.stdev(errs) if len(errs) > 1 else 0.0,
                    "ratio": statistics.mean(ratios) if ratios else None,
                    "mode_ece": statistics.mean(eces) if eces else None}
            summary.setdefault(on, {})[ablation] = cell
            spread = f" ± {cell['at_6s_std']:.2f}" if len(errs) > 1 else ""
            ratio = "–" if cell["ratio"] is None else f"{cell['ratio']:.2f}"
            ece = "–" if cell["mode_ece"] is None else f"{cell['mode_ece']:.3f}"
            label = "none (every input)" if ablation == "full" else ablation
            one = "–" if cell["at_1s"] is None else f"{cell['at_1s']:.2f}"
            lines.append(f"| {on} | {label} | {cell['runs']} | {cell['samples']} | {one} | "
                         f"{cell['at_6s']:.2f}{spread} | {ratio} | {ece} |")
    return "\n".join(lines) + "\n", summary


def made_by(ckpts: list[Path], ons: list[str], ablations: list[str]) -> str:
    """The command of this table, as the docs show it."""
    parts = ["python research/layer_ablation.py"]
    parts += [f"--ckpt <runs>/{c.parents[1].name}/checkpoints/{c.name}" for c in ckpts]
    for text in ons:
        name, over = parse_on(text)
        parts.append(f'--on "{name}={" ".join(portable_arg(o) for o in over)}"')
    parts.append("--ablate " + " ".join(ablations))
    return " ".join(parts)


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ckpt", action="append", required=True, type=Path, help="a checkpoint (repeat: seeds)")
    p.add_argument("--on", action="append", required=True, help="NAME=<eval.py overrides> (repeat)")
    p.add_argument("--ablate", nargs="+", default=list(DEFAULT_ABLATIONS), type=ablation_name,
                   help=f"what each evaluation leaves out: {', '.join(CHOICES)}, or several joined by +")
    p.add_argument("--eval-arg", action="append", default=[], help="an override for every evaluation")
    p.add_argument("--runs", type=Path, default=ROOT / "outputs" / "layer_ablation")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "layer_ablation")
    args = p.parse_args(argv)
    for ckpt in args.ckpt:
        if not ckpt.is_file():
            raise SystemExit(f"--ckpt {ckpt}: no such checkpoint file")
    ons = [parse_on(text) for text in args.on]
    records = []
    todo = [(c, n, o, a) for c in args.ckpt for n, o in ons for a in ["full", *args.ablate]]
    for k, (ckpt, name, on, ablation) in enumerate(todo, 1):
        run = ckpt.parents[1].name
        m = evaluate(ckpt.resolve(), on, ablation, args.runs / run / name / ablation, args.eval_arg)
        records.append({"run": run, "on": name, "ablation": ablation, "samples": m["samples"],
                        "at_6s": m["metrics"]["at_6s"], "at_1s": m["metrics"].get("at_1s"), "ade": m["metrics"]["ade"],
                        "mode_ece": m["metrics"].get("mode_ece")})
        print(f"[{k}/{len(todo)}] {run} {name} without {ablation}: @6s {records[-1]['at_6s']:.3f} m", flush=True)
    table, summary = ablation_table(records, args.ablate)
    command = made_by(args.ckpt, args.on, args.ablate)
    table = (f"# Inputs left out at test time\n\nMade by `{command}` on {describe_cpu()}. The selected mode's "
             "error at 1 s and at the last step; × every layer: the mean of each checkpoint's @6s ratio to its own "
             f"score with every input.\n\n{table}")
    args.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.out / "results.json", json.dumps({"command": command, "records": records,
                                                             "summary": summary}, indent=1))
    atomic_write_text(args.out / "table.md", table)
    print(table)


if __name__ == "__main__":
    main()
