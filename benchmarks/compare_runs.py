"""Two groups of finished training runs (same command, different seeds), side by side.

    python benchmarks/compare_runs.py --a "mix_shards=32" outputs/mix/k32-s* --b "mix_shards=1" outputs/mix/k1-s* \
        [--metrics ade fde at_1s cross_ade]

Reads each run's ``train_metrics.json`` (its ``test`` metrics and ``seed``) and prints, per metric,
every seed's value, each group's mean ± standard deviation, and the paired difference a − b over the
seeds both groups have, with its standard error: a difference larger than twice its standard error
is marked as such. Markdown, ready to paste.
"""
import argparse
import json
import math
from pathlib import Path


def load(dirs: list[str]) -> dict[int, dict]:
    out = {}
    for d in dirs:
        path = Path(d) / "train_metrics.json"
        if not path.is_file():
            raise SystemExit(f"{path}: not found (is the run finished?)")
        run = json.loads(path.read_text())
        if "test" not in run:
            raise SystemExit(f"{path}: no test metrics (train with test_after_fit=true)")
        out[int(run["seed"])] = run["test"]
    return out


def mean_std(xs: list[float]) -> tuple[float, float]:
    m = sum(xs) / len(xs)
    return m, (math.sqrt(sum((x - m) ** 2 for x in xs) / (len(xs) - 1)) if len(xs) > 1 else float("nan"))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--a", nargs="+", required=True, metavar=("LABEL", "RUN"))
    p.add_argument("--b", nargs="+", required=True, metavar=("LABEL", "RUN"))
    p.add_argument("--metrics", nargs="+", default=["ade", "fde", "at_1s", "cross_ade", "along_ade", "min_ade_3"])
    args = p.parse_args()
    (la, *ra), (lb, *rb) = args.a, args.b
    a, b = load(ra), load(rb)
    paired = sorted(set(a) & set(b))
    print(f"| metric (m) | {la}: per seed | {la}: mean ± std | {lb}: per seed | {lb}: mean ± std | "
          f"paired {la} − {lb} (n = {len(paired)}) |")
    print("|---|---|---|---|---|---|")
    for m in args.metrics:
        cells = []
        for group in (a, b):
            xs = [group[s][m] for s in sorted(group)]
            mu, sd = mean_std(xs)
            cells += [", ".join(f"{x:.2f}" for x in xs), f"{mu:.2f} ± {sd:.2f}"]
        diffs = [a[s][m] - b[s][m] for s in paired]
        if diffs:
            mu, sd = mean_std(diffs)
            se = sd / math.sqrt(len(diffs)) if len(diffs) > 1 else float("nan")
            flag = " (> 2 SE)" if len(diffs) > 1 and abs(mu) > 2 * se else ""
            cells.append(f"{mu:+.2f} ± {se:.2f} SE{flag}")
        else:
            cells.append("—")
        print(f"| {m} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
