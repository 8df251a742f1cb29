"""End-to-end ``eval.py`` speed for the paper's model (MobileNet-v2, 300×300) on ~10k test samples.

    python benchmarks/eval_throughput.py [--scenes 80] [--precision 32 bf16] [train.py overrides for the model ...]
    python benchmarks/eval_throughput.py --forward [--batch 32 64 256] [--repeats 3] experiment=interaction
    python benchmarks/eval_throughput.py --pictures 24 [--repeats 3]

``--forward``: the evaluation's forward pass alone (``mtp.evaluation.loop.forward_batches``, fp32, in memory, random
rasters of the model's raster config) at each ``--batch`` size, with the batch norms folded into the convolutions
(``evaluation.fold_batch_norm``, the default) and without, the arms alternated ``--repeats`` times (medians): a
ratio measured side by side.

``--pictures N``: the results page's world pictures (the evaluation draws one per picked sample), N of them on scenes
of the built-in world at the page's size, drawn as a figure each (``scene_figure``) and on one reused
``SceneCanvas`` (what the evaluation does), the arms alternated ``--repeats`` times (medians).

Trains a throw-away checkpoint for 2 steps (the weights do not change the speed), precomputes the
synthetic world with ``--scenes`` scenes if needed (80 give ~10k test samples), then runs
``src/eval.py`` on the test split once per precision and prints the wall time of the whole command and
the inference + metrics rate that eval.py records in metrics.json.
"""
import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(script: str, *args: str) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, str(ROOT / "src" / script), *args], check=True)
    return time.perf_counter() - start


def forward(overrides: list[str], batches: list[int], repeats: int, samples: int) -> None:
    """The forward-pass table of ``--forward`` (see the module docstring)."""
    import statistics

    import torch
    from hydra import compose, initialize_config_dir

    sys.path.insert(0, str(ROOT / "src"))
    from mtp.evaluation.loop import forward_batches
    from mtp.hardware import describe_cpu
    from mtp.run.builders import build_model, run_config

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("train", [*overrides, "paths.run_dir=outputs/benchmarks/eval_throughput"])
    torch.manual_seed(0)
    model = build_model(cfg, run_config(cfg)).eval()
    channels, size = next(model.backbone.parameters()).shape[1], int(cfg.raster.size)
    steps = int(cfg.data.samples.history_steps)

    def data(b: int) -> list[dict]:
        g = torch.Generator().manual_seed(b)
        return [{"raster": torch.randint(0, 256, (b, channels, size, size), dtype=torch.uint8, generator=g),
                 "state": torch.rand(b, 3, generator=g) * 10, "history": torch.zeros(b, steps, 2),
                 "history_valid": torch.ones(b, steps, dtype=torch.bool)} for _ in range(max(1, samples // b))]

    arms = [(b, fold) for b in batches for fold in (False, True)]
    loaders = {b: data(b) for b in batches}
    rates: dict = {arm: [] for arm in arms}
    cpu = torch.device("cpu")
    for _ in range(repeats):
        for b, fold in arms:
            for _ in forward_batches(model, loaders[b][:1], cpu, "32", progress=False, fold_batch_norm=fold):
                pass                                                         # warm-up
            start = time.perf_counter()
            n = sum(len(batch["state"]) for batch, _ in forward_batches(model, loaders[b], cpu, "32", progress=False,
                                                                         fold_batch_norm=fold))
            rates[(b, fold)].append(n / (time.perf_counter() - start))
    med = {arm: statistics.median(r) for arm, r in rates.items()}
    base = med[(max(batches), False)]
    print(f"\nforward pass, fp32, {torch.get_num_threads()} threads, {cfg.raster.size} px, {channels} channels, "
          f"median of {repeats} alternated runs of ~{samples} samples (CPU {describe_cpu()}; {' '.join(overrides)}):")
    print("| batch | batch norm | samples/s | runs | against unfolded at that batch | against batch "
          f"{max(batches)} unfolded |\n|---:|---|---:|---|---:|---:|")
    for b, fold in arms:
        print(f"| {b} | {'folded' if fold else 'as trained'} | {med[(b, fold)]:.0f} | "
              f"{', '.join(f'{x:.0f}' for x in rates[(b, fold)])} | {med[(b, fold)] / med[(b, False)]:.2f}x | "
              f"{med[(b, fold)] / base:.2f}x |")


def pictures(n: int, repeats: int) -> None:
    """The world-picture table of ``--pictures`` (see the module docstring)."""
    import statistics

    import matplotlib.pyplot as plt
    import numpy as np
    from hydra import compose, initialize_config_dir
    from hydra.utils import instantiate

    sys.path.insert(0, str(ROOT / "src"))
    from mtp.evaluation.pictures import SceneCanvas, figure_rgb, scene_figure
    from mtp.hardware import describe_cpu

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        src = instantiate(compose("train", ["data.source.num_scenes=8"]).data.source)
    cases = []
    for sid in src.scene_ids():
        scene = src.load(sid)
        for t in (10, 30, 50):
            k = int(np.flatnonzero(scene.tracks.valid[:, t])[0])
            ahead = scene.tracks.position[k, t] + np.stack([np.linspace(1, 40, 60), np.zeros(60)], 1)
            cases.append((scene, t, {"track_id": [scene.tracks.ids[k]], "traj": np.stack(
                [ahead, ahead + [0, 4.0], ahead - [0, 4.0]])[None], "probs": np.array([[0.6, 0.3, 0.1]])}))
    cases = (cases * (n // len(cases) + 1))[:n]

    def each():
        for scene, t, pred in cases:
            fig = scene_figure(scene, t, pred, size_in=3.8)
            figure_rgb(fig)
            plt.close(fig)

    def reused():
        canvas = SceneCanvas(size_in=3.8)
        for scene, t, pred in cases:
            canvas.picture(scene, t, pred)
        canvas.close()

    arms = {"a figure each (scene_figure)": each, "one SceneCanvas": reused}
    times: dict = {name: [] for name in arms}
    each()                                                                     # warm-up
    for _ in range(repeats):
        for name, f in arms.items():
            start = time.perf_counter()
            f()
            times[name].append((time.perf_counter() - start) / n * 1e3)
    med = {name: statistics.median(v) for name, v in times.items()}
    first = next(iter(med.values()))
    print(f"\nworld pictures, {n} a run at 3.8 in (the page's), median of {repeats} alternated runs (CPU "
          f"{describe_cpu()}):\n| drawn as | ms a picture | runs | speed against a figure each |\n|---|---:|---|---:|")
    for name in arms:
        print(f"| {name} | {med[name]:.0f} | {', '.join(f'{x:.0f}' for x in times[name])} | "
              f"{first / med[name]:.2f}x |")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--forward", action="store_true", help="the forward pass alone: batch sizes x batch norm folded")
    p.add_argument("--batch", type=int, nargs="+", default=[32, 64, 256], help="with --forward")
    p.add_argument("--repeats", type=int, default=3, help="with --forward or --pictures")
    p.add_argument("--pictures", type=int, default=0, help="N world pictures: a figure each vs one reused canvas")
    p.add_argument("--samples", type=int, default=1024, help="with --forward: samples a run")
    p.add_argument("--scenes", type=int, default=80)
    p.add_argument("--precision", nargs="+", default=["32", "bf16"], help="auto resolves per machine (mtp.hardware)")
    p.add_argument("overrides", nargs="*", help="train.py overrides for the model, e.g. model.channels_last=true")
    a = p.parse_args()
    if a.forward:
        return forward(a.overrides, a.batch, a.repeats, a.samples)
    if a.pictures:
        return pictures(a.pictures, a.repeats)
    data = [f"data.source.num_scenes={a.scenes}"]
    with tempfile.TemporaryDirectory() as tmp:
        run("train.py", *data, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none",
            "trainer.enable_progress_bar=false", f"hydra.run.dir={tmp}/train", *a.overrides)
        ckpt = f"{tmp}/train/checkpoints/last.ckpt"
        print("| precision | test samples | eval.py wall s | inference + metrics samples/s | ADE | FDE |\n"
              "|---|---:|---:|---:|---:|---:|")
        for prec in a.precision:
            wall = run("eval.py", f"ckpt_path={ckpt}", "data=synthetic", *data, f"evaluation.precision={prec}",
                       f"hydra.run.dir={tmp}/eval-{prec}", "evaluation.progress=false")
            m = json.loads(Path(f"{tmp}/eval-{prec}/metrics.json").read_text())
            print(f"| {prec} | {m['samples']} | {wall:.0f} | {m['samples_per_second']:.0f} | {m['metrics']['ade']:.4f} "
                  f"| {m['metrics']['fde']:.4f} |", flush=True)
        hw = m["hardware"]
        print(f"\nCPU {hw['cpu']} ({', '.join(hw['cpu_flags'])}; bf16 "
              f"{'native' if hw['cpu_bf16_native'] else 'emulated'})")


if __name__ == "__main__":
    main()
