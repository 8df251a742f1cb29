import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
AV2_DIR = ROOT.parent / "shared" / "data" / "av2-forecasting"
os.environ.setdefault("MTP_ROOT", str(ROOT))

# Small but real: 3x3-intersection towns, 9 s scenes, 64x64 rasters with the paper's 60 m view.
TINY_WORLD = dict(num_scenes=5, seed=3, duration_s=9.0, warmup_s=6.0, grid=(3, 3))
TINY_RASTER = dict(size=64, resolution=60.0 / 64)


@pytest.fixture(scope="session")
def av2_dir() -> Path:
    assert AV2_DIR.is_dir(), f"real AV2 test data expected at {AV2_DIR}"
    return AV2_DIR


@pytest.fixture(scope="session")
def synthetic_scene():
    from mtp.sources.synthetic import SyntheticSource

    return SyntheticSource(**TINY_WORLD).load("synth-000001")


def compose(config_name: str, overrides: list[str]):
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=overrides)


def tiny_overrides(tmp_path: Path, workers: bool = True, **extra) -> list[str]:
    w = TINY_WORLD
    out = [f"data.source.num_scenes={w['num_scenes']}", f"data.source.seed={w['seed']}",
           f"data.source.duration_s={w['duration_s']}", f"data.source.warmup_s={w['warmup_s']}",
           "data.source.grid=[3,3]", f"raster.size={TINY_RASTER['size']}",
           f"raster.resolution={TINY_RASTER['resolution']}", f"paths.data_dir={tmp_path}/data"]
    out += ["workers=1"] if workers else []
    return out + [f"{k}={v}" for k, v in extra.items()]


@pytest.fixture(scope="session")
def shared_data_dir(tmp_path_factory) -> Path:
    """One tiny precomputed world for every training test."""
    return tmp_path_factory.mktemp("shared-data")


def train_cfg(run_dir: Path, data_dir: Path, *overrides: str, config_name: str = "train"):
    """A composed config as Hydra's app would see it, with its run dir set."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    base = tiny_overrides(data_dir.parent, workers=config_name == "train")
    base = [o for o in base if not o.startswith("paths.data_dir")] + [f"paths.data_dir={data_dir}"]
    if config_name == "train":
        base += ["backbone=tiny_cnn", "model.head_hidden=[32]", "data.loader.batch_size=8",
                 "data.loader.num_workers=0", "trainer.accelerator=cpu", "trainer.enable_progress_bar=false",
                 "trainer.enable_model_summary=false"]
        if any(o.startswith("model=") for o in overrides):  # a baseline has no head
            base = [o for o in base if not o.startswith("model.")]
    else:
        base = [o for o in base if o.startswith("paths.")]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = hydra_compose(config_name=config_name, overrides=base + list(overrides), return_hydra_config=True)
    with open_dict(cfg):
        cfg.hydra.runtime.output_dir = str(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    HydraConfig.instance().set_config(cfg)
    return cfg


@pytest.fixture(scope="session")
def tiny_ckpt(tmp_path_factory, shared_data_dir) -> Path:
    """An MTP-disp M=2 checkpoint after 2 steps on the tiny world."""
    from mtp.training import train

    run = tmp_path_factory.mktemp("ckpt")
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none",
                    "loss=mtp_disp", "modes=2"))
    return run / "checkpoints" / "last.ckpt"


def eval_cfg(run_dir: Path, data_dir: Path, *overrides: str):
    return train_cfg(run_dir, data_dir, "num_workers=0", "progress=false", *overrides, config_name="eval")


def cli(script: str, *args: str, timeout: int = 300):
    import subprocess
    import sys

    return subprocess.run([sys.executable, str(ROOT / "src" / script), *args], capture_output=True, text=True,
                          timeout=timeout)
