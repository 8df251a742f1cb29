"""How close a layer dropped from a drawn raster comes to the raster drawn without it: the fidelity of
``model.layer_dropout``.

``mtp.data.augment.drop_raster_layers`` finds a layer's pixels in the drawn raster by their colours and gives them
what lies under them if the layer lay on the road (the road's colour; empty for the drivable area; one lane colour
for the lane directions). Per source and layer, over a few samples of every scene read: the pixels the layer
changes (the full raster against the one drawn with ``raster.drop_layers=[layer]``) and the share of them the
dropped raster gets exactly right.

    python research/layer_dropout_fidelity.py [--data ../shared/data] [--interaction <dir>] [--scenes 8]
        [--samples 4] [--out docs/results/layer_dropout_fidelity.md]

The raster is the CPU presets' (128 px at 0.46875 m/px). ``--interaction``: INTERACTION's training locations
(at most ``--scenes`` scenes, evenly spread); the sample of ``../shared/data/interaction`` otherwise. The held-out
locations are not read.
"""
import argparse
import dataclasses
import os
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("MTP_ROOT", str(ROOT))

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402

from mtp.data.augment import DROPPABLE, drop_raster_layers  # noqa: E402
from mtp.data.raster import RasterConfig, SceneRasterizer  # noqa: E402
from mtp.data.samples import SampleConfig, cut_samples  # noqa: E402
from mtp.reporting.runs import publish_study  # noqa: E402


def fidelity(scenes, cfg: RasterConfig, samples: int = 4) -> dict[str, tuple[int, int]]:
    """{layer: (pixels the layer changes, of them those the dropped raster gets right)} over ``samples``
    evenly spread samples of every scene."""
    out = {layer: [0, 0] for layer in DROPPABLE}
    without = {layer: dataclasses.replace(cfg, drop_layers=(layer,)) for layer in DROPPABLE}
    for scene in scenes:
        s = cut_samples(scene, SampleConfig())
        if not len(s["t"]):
            continue
        picks = np.unique(np.linspace(0, len(s["t"]) - 1, samples).astype(int))
        at = [(int(s["track_index"][k]), int(s["t"][k])) for k in picks]

        def draw(c):
            r = SceneRasterizer(scene, c)
            return torch.stack([torch.from_numpy(r.render(n, t)).permute(2, 0, 1) for n, t in at])
        full = draw(cfg)
        for layer in DROPPABLE:
            want = draw(without[layer])
            changed = (want != full).any(1)
            right = (drop_raster_layers(full, layer) == want).all(1) & changed
            out[layer][0] += int(changed.sum())
            out[layer][1] += int(right.sum())
    return {k: (a, b) for k, (a, b) in out.items()}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", default=str(ROOT.parent / "shared" / "data"))
    p.add_argument("--interaction", default=None, help="INTERACTION's full recordings (default: the sample)")
    p.add_argument("--scenes", type=int, default=8, help="at most this many scenes a source")
    p.add_argument("--samples", type=int, default=4, help="samples a scene")
    p.add_argument("--out", default=None, help="a markdown file for the table")
    a = p.parse_args()
    from hydra.utils import instantiate

    from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, LOCATION_OF_SCENE
    from mtp.reporting.transfer import ROOT_OF, SOURCES

    cfg = RasterConfig(size=128, resolution=0.46875)
    roots = {"interaction": (a.interaction or str(Path(a.data) / "interaction"), "INTERACTION, training locations")}
    roots.update({config: (str(Path(a.data) / ROOT_OF[config]), label) for config, label in SOURCES.items()})
    lines = ["| source | scenes | " + " | ".join(DROPPABLE) + " |", "|---|---:|" + "---:|" * len(DROPPABLE)]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        for config, (root, label) in roots.items():
            if not Path(root).exists():
                continue
            src = instantiate(compose("train", overrides=[f"data={config}", f"data.root={root}"]).data.source)
            ids = [s for s in src.scene_ids() if config != "interaction"
                   or re.match(LOCATION_OF_SCENE, s).group(1) not in HELD_OUT_LOCATIONS]
            ids = ids[::max(1, len(ids) // a.scenes)][:a.scenes]
            got = fidelity((src.load(s) for s in ids), cfg, a.samples)
            cells = [f"{b / n:.0%} of {n:,}" if n else "–" for n, b in got.values()]
            lines.append(f"| {label} | {len(ids)} | " + " | ".join(cells) + " |")
    publish_study("research/layer_dropout_fidelity.py", sys.argv[1:], "per layer: the share of the pixels it changes "
                  "that a layer dropped from the drawn raster gets exactly right, of that many pixels "
                  f"({a.samples} samples a scene, 128 px at 0.46875 m/px).", lines, a.out, hide=a.interaction)

if __name__ == "__main__":
    main()
