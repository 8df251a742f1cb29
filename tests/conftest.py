"""Fixtures compose configs the way users do: ``debug=tiny`` (the tiny world, 64 px rasters, a
tiny backbone, CPU) for training, ``data=debug raster=debug`` for the configs without experiments.

Real sample data (Argoverse 2, Waymo, nuScenes files) is found at ``$MTP_SAMPLE_DATA``
(default: ``../shared/data`` beside the repository). Where it is absent the tests that read it are
skipped with a line saying where it goes, unless ``MTP_REQUIRE_SAMPLE_DATA=1`` (CI) makes that a failure.
"""
import contextlib
import os
import subprocess
import sys
from pathlib import Path

# Two pytest-xdist workers share the CI's two cores: one compute thread each, and in every process they
# start (inherited), or their thread pools oversubscribe the cores and tiny ops spin-wait (measured on
# the 2-core AMD EPYC, avx2, 2026-12-20: the suite 14.1 -> 12.8 min, its thread-bound files test_overfit.py
# 201 -> 39 s and test_mix.py 192 -> 70 s of worker time; test_overfit.py alone, one process, 46.8 -> 39.5 s).
# Set before anything imports torch; a value the user exported wins.
os.environ.setdefault("OMP_NUM_THREADS", "1")
# precision: auto's measurement (mtp.run.precision) is cached per test run here, never in the user's home
os.environ["MTP_CACHE_DIR"] = __import__("tempfile").mkdtemp(prefix="mtp-test-cache-")
__import__("atexit").register(__import__("shutil").rmtree, os.environ["MTP_CACHE_DIR"], True)

import pytest  # noqa: E402

from mtp.cli import sample_data_dir  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = sample_data_dir()
os.environ.setdefault("MTP_ROOT", str(ROOT))

DEBUG = ["data=debug", "raster=debug"]      # the debug preset's world and raster, for precompute / eval / render
DEBUG_RASTER = {"size": 64, "resolution": 0.9375}   # conf/raster/debug.yaml, for assertions
# conf/data/debug.yaml's world, for tests that build the source directly
DEBUG_WORLD = dict(num_scenes=5, seed=3, duration_s=9.0, warmup_s=6.0, grid=(3, 3))


def sample_data(name: str) -> Path:
    """``$MTP_SAMPLE_DATA/<name>``; skips (or, under ``MTP_REQUIRE_SAMPLE_DATA=1``, fails) without it."""
    path = SAMPLE_DATA / name
    if not path.is_dir():
        msg = (f"real sample data {name}/ not found in {SAMPLE_DATA} (put ../shared/data beside the repository "
               f"or set MTP_SAMPLE_DATA to the folder that holds {name}/)")
        if os.environ.get("MTP_REQUIRE_SAMPLE_DATA") == "1":
            pytest.fail(msg)
        pytest.skip(msg)
    return path


@pytest.fixture(scope="package")
def av2_dir() -> Path:
    return sample_data("av2-forecasting")


@pytest.fixture(scope="package")
def synthetic_scene():
    from mtp.data.sources.synthetic import SyntheticSource

    return SyntheticSource(**DEBUG_WORLD).load("synth-000001")


def options(group: str) -> list[str]:
    """The options of a config group: its yaml files in ``conf/<group>``, without the shared bases (``_*.yaml``)."""
    return sorted(p.stem for p in (ROOT / "conf" / group).glob("*.yaml") if not p.stem.startswith("_"))


def compose(config_name: str, overrides: list[str], return_hydra_config: bool = False):
    """A config composed as Hydra's app would (``paths.run_dir`` must be given where it is read)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return hydra_compose(config_name=config_name, overrides=overrides, return_hydra_config=return_hydra_config)


def debug_overrides(tmp_path: Path, workers: bool = True, **extra) -> list[str]:
    """For precompute / render_examples: the debug world and raster, shards under ``tmp_path/data``."""
    return DEBUG + [f"paths.data_dir={tmp_path}/data"] + (["workers=1"] if workers else []) + [
        f"{k}={v}" for k, v in extra.items()]


@pytest.fixture(scope="package")
def shared_data_dir(tmp_path_factory) -> Path:
    """One tiny precomputed world for every training test."""
    return tmp_path_factory.mktemp("shared-data")


def train_cfg(run_dir: Path, data_dir: Path, *overrides: str):
    """``train.yaml`` with ``debug=tiny``, run dir ``run_dir`` and shards under ``data_dir``."""
    run_dir.mkdir(parents=True, exist_ok=True)
    return compose("train", ["debug=tiny", f"paths.data_dir={data_dir}", f"paths.run_dir={run_dir}",
                             *overrides])


def eval_cfg(run_dir: Path, data_dir: Path, *overrides: str):
    """``eval.yaml`` with one loader process, no progress bar and no map pictures on the results page (their own
    tests ask for them: ``evaluation.report.world=true``; add ``*DEBUG`` for a baseline)."""
    run_dir.mkdir(parents=True, exist_ok=True)
    return compose("eval", [f"paths.data_dir={data_dir}", f"paths.run_dir={run_dir}", "evaluation.num_workers=0",
                            "evaluation.progress=false", "workers=1", "evaluation.report.world=false", *overrides])


@pytest.fixture(scope="package")
def tiny_ckpt(tmp_path_factory, shared_data_dir) -> Path:
    """An MTP-disp M=2 checkpoint after 2 steps on the tiny world."""
    from mtp.run.train import train

    run = tmp_path_factory.mktemp("ckpt")
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none",
                    "loss=mtp_disp", "modes=2"))
    return run / "checkpoints" / "last.ckpt"


def tiny_model(modes: int, horizon: int, loss, hidden=(32,), raster_size: int = 16, module: dict | None = None,
               **head):
    """A TrajectoryPredictor built in Python (no config): tiny_cnn backbone, Adam 1e-4; ``module``: more of
    its arguments."""
    from functools import partial

    import torch

    from mtp.models.backbones import create_backbone
    from mtp.models.head import MultiModalHead
    from mtp.models.module import TrajectoryPredictor

    return TrajectoryPredictor(create_backbone("tiny_cnn"),
                               partial(MultiModalHead, modes=modes, horizon=horizon, hidden=tuple(hidden), **head),
                               loss, optimizer=partial(torch.optim.Adam, lr=1e-4), raster_size=raster_size,
                               **(module or {}))


# Command-line runs of the entry points use the same preset.
DEBUG_CLI = ["debug=tiny", "logger=none"]


@contextlib.contextmanager
def user_error(match: str):
    """What a bad input that an entry point ends in ``error: <one line>`` (status 2) raises, checked
    in-process: one of :data:`mtp.cli.USER_ERRORS`, its message matching ``match`` and one line. For
    inputs whose command-line run is covered once elsewhere (each CLI start costs ~10 s of imports)."""
    from mtp.cli import USER_ERRORS

    with pytest.raises(USER_ERRORS, match=match) as err:
        yield err
    assert "\n" not in str(err.value).strip(), str(err.value)


def cli(script: str, *args: str, timeout: int = 300):
    return subprocess.run([sys.executable, str(ROOT / "src" / script), *args], capture_output=True, text=True,
                          timeout=timeout)
