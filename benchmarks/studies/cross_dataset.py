"""A checkpoint and the UKF / CV baselines on the real sample scenes of every source, one table.

    python benchmarks/studies/cross_dataset.py --ckpt outputs/train/<run>/checkpoints/last.ckpt [--data ../shared/data]

For each source (Argoverse 2, Waymo Open Motion, nuScenes through ScenarioNet) runs
``src/eval.py ... split=all`` three times: the checkpoint (its raster config, the source's samples),
``baseline=ukf`` and ``baseline=cv`` (the same samples: sample cutting does not depend on the raster),
each into ``--out/<source>-<predictor>/``, then prints a markdown table of ADE, FDE, @1s and @6s of
the selected mode, minADE over the modes, and the number of samples. Precomputed shards go to
``paths.data_dir`` as usual (made once, reused).
"""
import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SOURCES = {  # name: (data config, root under the sample data folder)
    "Argoverse 2": ("av2", "av2-forecasting"),
    "Waymo Open Motion": ("waymo", "womd/motion_data_one_scenario.tfrecord"),
    "nuScenes (ScenarioNet)": ("scenarionet", "nuscenes-scenarionet"),
}


def evaluate(out: Path, *args: str, split: str = "all") -> dict:
    cmd = [sys.executable, str(ROOT / "src" / "eval.py"), *args, f"split={split}", f"hydra.run.dir={out}",
           "evaluation.progress=false"]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{r.stderr[-2000:]}")
    return json.loads((out / "metrics.json").read_text())


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--ckpt", required=True)
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    p.add_argument("--out", default=str(ROOT / "outputs" / "cross_dataset"))
    p.add_argument("--label", default="CPU model")
    a = p.parse_args()
    rows = []
    for name, (data, root) in SOURCES.items():
        source = [f"data={data}", f"data.root={Path(a.data) / root}"]
        for label, args in ((a.label, [f"ckpt_path={a.ckpt}"]), ("UKF", ["baseline=ukf"]), ("CV", ["baseline=cv"])):
            res = evaluate(Path(a.out) / f"{data}-{label.split()[0].lower()}", *args, *source)
            m = res["metrics"]
            rows.append((name, label, m, res.get("samples", m.get("samples"))))
    print("| source | predictor | samples | ADE | FDE | @1s | @6s | minADE |")
    print("|---|---|---:|---:|---:|---:|---:|---:|")
    for name, label, m, n in rows:
        min_ade = next((v for k, v in sorted(m.items()) if k.startswith("min_ade")), float("nan"))
        print(f"| {name} | {label} | {n} | {m['ade']:.2f} | {m['fde']:.2f} | {m['at_1s']:.2f} | {m['at_6s']:.2f} "
              f"| {min_ade:.2f} |")


if __name__ == "__main__":
    main()
