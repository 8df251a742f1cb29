"""Hostile inputs and faults, fast cases (docs/RELIABILITY.md lists the promises; the long drill is
benchmarks/fault_drill.py): checkpoints that would run code, bad numbers in scenes, missing and
broken files, corrupted shards, interrupted runs, config errors that must surface before any work."""
import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
from contextlib import contextmanager

import numpy as np
import pytest
import torch

from conftest import DEBUG, ROOT, cli, compose, debug_overrides, eval_cfg, train_cfg
from mtp.data.precompute import DatasetErrors, DatasetSpec, check_failures, precompute
from mtp.data.scene import LaneSegment
from mtp.data.sources.synthetic import SyntheticSource
from mtp.data.store import MAGIC, ShardError, read_manifest
from mtp.data.validate import SceneError, ValidationConfig, validate_scene
from mtp.run.builders import dataset_spec, ensure_dataset
from mtp.run.checkpoints import CheckpointMismatch, UnsafeCheckpoint
from mtp.run.evaluate import evaluate
from mtp.run.train import train


@contextmanager
def deadline(seconds: int):
    """Fail instead of hanging (a NaN lane point once made OpenCV spin forever)."""
    def fail(*_):
        raise TimeoutError(f"did not finish within {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


# --- a checkpoint is data, never code -------------------------------------------------------------

class Payload:
    """Unpickling it would create a marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (pathlib.Path.touch, (pathlib.Path(self.marker),))


def _ckpt_with(tiny_ckpt, tmp_path, name, **changes) -> pathlib.Path:
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    for key, value in changes.items():
        if key == "mtp_config":
            ckpt["mtp_config"] = value
        else:
            ckpt[key] = value
    path = tmp_path / name
    torch.save(ckpt, path)
    return path


def test_a_checkpoint_that_would_run_code_is_refused_everywhere(tmp_path, shared_data_dir, tiny_ckpt):
    marker = tmp_path / "MARKER"
    evil = _ckpt_with(tiny_ckpt, tmp_path, "evil.ckpt", extra=Payload(marker))
    with pytest.raises(UnsafeCheckpoint, match="could run code when loaded"):
        evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={evil}"))
    with pytest.raises(UnsafeCheckpoint):      # as the lane-following fallback
        from mtp.run.builders import build_fallback, load_checkpoint

        build_fallback(str(evil), load_checkpoint(tiny_ckpt)[1])
    with pytest.raises(UnsafeCheckpoint):      # as a checkpoint to resume from
        train(train_cfg(tmp_path / "r", shared_data_dir, f"ckpt_path={evil}", "trainer.max_steps=3", "logger=none"))
    r = cli("eval.py", f"ckpt_path={evil}", f"paths.output_dir={tmp_path}")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith(f"error: {evil}: refused")
    assert not marker.exists()


@pytest.mark.parametrize("where,node", [
    ("model.backbone", {"_target_": "shutil.copyfile", "src": "{ckpt}", "dst": "{marker}"}),
    ("model.loss", {"_target_": "os.system", "_args_": ["touch {marker}"]}),
    ("data.source", {"_target_": "builtins.open", "file": "{marker}", "mode": "w"}),
    ("model.head", {"_target_": "mtp.models.head.MultiModalHead", "_partial_": True,
                    "extra": {"_target_": "pathlib.Path.touch", "self": "{marker}"}}),
])
def test_a_saved_config_may_only_build_mtp_classes(tmp_path, shared_data_dir, tiny_ckpt, where, node):
    marker = tmp_path / "MARKER"
    config = torch.load(tiny_ckpt, weights_only=True)["mtp_config"]
    text = json.dumps(node).replace("{marker}", str(marker)).replace("{ckpt}", str(tiny_ckpt))
    parent, key = where.split(".")
    config[parent][key] = json.loads(text)
    bad = _ckpt_with(tiny_ckpt, tmp_path, "foreign.ckpt", mtp_config=config)
    with pytest.raises(UnsafeCheckpoint, match=r"refusing to build '(shutil|os|builtins|pathlib)"):
        evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={bad}"))
    r = cli("eval.py", f"ckpt_path={bad}", f"paths.output_dir={tmp_path}")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()[-1]) < 400 and "refusing to build" in r.stderr
    assert not marker.exists()


def test_files_that_are_no_checkpoint_give_one_line_errors(tmp_path, shared_data_dir, tiny_ckpt):
    text = tmp_path / "notes.ckpt"
    text.write_text("hello, I am not a checkpoint\n")
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(tiny_ckpt.read_bytes()[:5000])
    for path in (text, cut):
        with pytest.raises(ValueError, match="not a readable checkpoint"):
            evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={path}"))
        r = cli("eval.py", f"ckpt_path={path}", f"paths.output_dir={tmp_path}")
        assert r.returncode == 2 and "Traceback" not in r.stderr and "not a readable checkpoint" in r.stderr
    # as ckpt_path of a training run: refused before any data is made
    data = tmp_path / "fresh-data"
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        train(train_cfg(tmp_path / "t", data, f"ckpt_path={text}", "logger=none"))
    assert not data.exists()


# --- interrupted runs ---------------------------------------------------------------------------------

def test_a_truncated_last_checkpoint_says_how_to_start_afresh(tmp_path, shared_data_dir):
    run = tmp_path / "run"
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none"))
    last = run / "checkpoints" / "last.ckpt"
    last.write_bytes(last.read_bytes()[:3000])          # e.g. the disk filled up
    with pytest.raises(ValueError, match=rf"{last}: not a readable checkpoint.*delete it .* to start the run afresh"):
        train(train_cfg(run, shared_data_dir, "trainer.max_steps=4", "trainer.limit_val_batches=1", "logger=none"))


def test_resuming_with_another_model_or_raster_is_refused(tmp_path, shared_data_dir):
    run = tmp_path / "run"
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none"))
    with pytest.raises(CheckpointMismatch, match=r"model\.head\.hidden: \[32\] -> \[16\]"):
        train(train_cfg(run, shared_data_dir, "trainer.max_steps=4", "model.head.hidden=[16]", "logger=none"))
    with pytest.raises(CheckpointMismatch, match=r"raster\.size: 64 -> 32"):
        train(train_cfg(run, shared_data_dir, "trainer.max_steps=4", "raster.size=32", "raster.resolution=1.875",
                        "logger=none"))


class CrashAt(__import__("lightning").Callback):
    """Dies like a killed process would: an exception in the middle of step ``step``."""

    def __init__(self, step: int):
        self.step = step

    def on_train_batch_start(self, trainer, pl_module, batch, batch_idx):
        if trainer.global_step == self.step:
            raise RuntimeError("simulated crash")


def test_resume_mid_epoch_is_exact(tmp_path, shared_data_dir):
    """Crashed after 6 of an epoch's batches and resumed, a run ends with the weights of one that
    never stopped (the loader skips what was trained on; benchmarks/fault_drill.py does it with kill -9)."""
    # validating every 3 steps gives the checkpoint callback its val/ade to save on
    common = ["trainer.limit_val_batches=1", "trainer.val_check_interval=3",
              "+callbacks.checkpoint.every_n_train_steps=3", "logger=none", "trainer.max_steps=10"]
    train(train_cfg(tmp_path / "straight", shared_data_dir, *common))
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(train_cfg(tmp_path / "crashed", shared_data_dir, *common,
                        f"+callbacks.crash={{_target_: {__name__}.CrashAt, step: 7}}"))
    mid = torch.load(tmp_path / "crashed" / "checkpoints" / "last.ckpt", weights_only=True)
    assert mid["global_step"] == 6 and mid["epoch"] == 0                      # the crash left a mid-epoch checkpoint
    train(train_cfg(tmp_path / "crashed", shared_data_dir, *common))            # the same folder resumes at 6
    a, b = (torch.load(tmp_path / d / "checkpoints" / "last.ckpt", weights_only=True) for d in ("straight", "crashed"))
    assert a["global_step"] == b["global_step"] == 9          # the last checkpoint of both (every 3 steps)
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])


def test_auto_resume_continues_the_csv_log(tmp_path, shared_data_dir):
    import csv

    run = tmp_path / "run"
    common = ["trainer.limit_val_batches=1", "trainer.log_every_n_steps=1", "+callbacks.checkpoint.every_n_train_steps=2"]
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=4", *common))
    first = list(csv.DictReader(open(run / "metrics.csv")))
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=8", *common))   # the same folder resumes at step 4
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    steps = sorted({int(float(r["step"])) for r in rows if r.get("train/loss")})
    assert steps[0] == min(int(float(r["step"])) for r in first if r.get("train/loss")) and steps[-1] >= 6
    kept = {(r["step"], r["train/loss"]) for r in rows if r.get("train/loss")}
    assert {(r["step"], r["train/loss"]) for r in first if r.get("train/loss")} <= kept   # the first run's rows stay


# --- bad numbers in scenes: reported, skipped or dropped, counted, never a hang ------------------------

class BrokenWorld(SyntheticSource):
    """The debug world with one scene broken the way real files break."""

    def __init__(self, broken: str, what: str = "nan_lane", **kw):
        super().__init__(**kw)
        self.broken, self.what = broken, what

    def load(self, scene_id):
        scene = super().load(scene_id)
        if scene_id != self.broken:
            return scene
        if self.what == "nan_lane":
            lid, lane = next(iter(scene.map.lanes.items()))
            line = lane.centerline.copy()
            line[len(line) // 2] = np.nan
            scene.map.lanes[lid] = LaneSegment(lid, line, lane.left_boundary, lane.right_boundary, lane.successors,
                                               lane.predecessors, lane.is_intersection)
        elif self.what == "far":
            scene.tracks.position[0, 3] = 1e30
        elif self.what == "fast":
            scene.tracks.velocity[1, 5] = (1e9, 0.0)
        return scene


def _spec(tmp_path, **data):
    cfg = compose("precompute", debug_overrides(tmp_path, **data))
    return cfg, dataset_spec(cfg)


def test_a_nan_lane_point_skips_its_scene_counted_and_never_hangs(tmp_path):
    from mtp.run.builders import plain

    cfg, spec = _spec(tmp_path)
    world = BrokenWorld("synth-000002", **{k: v for k, v in plain(cfg.data.source).items() if k != "_target_"})
    with deadline(120):
        m = precompute(world, spec, tmp_path / "shards", workers=1, progress=False)
    assert m["complete"] and list(m["skipped_scenes"]) == ["synth-000002"]
    assert "lane" in m["skipped_scenes"]["synth-000002"] and "centerline has 1 non-finite points" in \
        m["skipped_scenes"]["synth-000002"]
    assert m["scenes"] == {"found": 5, "asked": 5, "used": 4, "skipped": 1}
    assert sum(s["samples"] for s in m["splits"].values()) > 0
    with pytest.raises(DatasetErrors, match=r"1 of 5 scenes were skipped \(data.strict=true\): synth-000002"):
        check_failures(m, tmp_path / "shards", strict=True, max_failed_fraction=1.0)
    with pytest.raises(DatasetErrors, match="more than data.max_failed_fraction=0.1"):
        check_failures(m, tmp_path / "shards", strict=False, max_failed_fraction=0.1)
    check_failures(m, tmp_path / "shards", strict=False, max_failed_fraction=0.25)   # within the allowance

    # on_error=drop keeps the scene without the bad lane, and counts it
    _, drop = _spec(tmp_path, **{"data.validation.on_error": "drop"})
    with deadline(120):
        m = precompute(world, drop, tmp_path / "dropped", workers=1, progress=False)
    assert not m["skipped_scenes"] and m["dropped_elements"] == {"lanes": 1} and m["dropped_samples"] == {}


@pytest.mark.parametrize("what,message", [
    ("far", r"track 0: position has a coordinate of 1e\+30 m"),
    ("fast", r"track 1: velocity of 1e\+09 m/s"),
])
def test_absurd_track_values_are_named(what, message):
    world = BrokenWorld("synth-000001", what, num_scenes=5, seed=3, duration_s=9.0, warmup_s=6.0, grid=(3, 3))
    scene = world.load("synth-000001")
    with pytest.raises(SceneError, match=f"scene synth-000001: {message}"):
        validate_scene(scene)
    kept, report = validate_scene(scene, ValidationConfig(on_error="drop"))
    row = 0 if what == "far" else 1
    assert report["dropped"] == {"tracks": 1} and not kept.tracks.valid[row].any()
    assert kept.tracks.valid.sum() == scene.tracks.valid.sum() - scene.tracks.valid[row].sum()


def test_a_scenario_without_its_parquet_is_counted_and_moves_no_split(tmp_path, av2_dir):
    root = tmp_path / "av2"
    shutil.copytree(av2_dir, root, ignore=shutil.ignore_patterns("*.md"))
    over = ["data=av2", f"data.root={root}", "raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1",
            "data.split.official=false", "data.max_failed_fraction=0.5"]
    before = read_manifest(ensure_dataset(compose("precompute", over), progress=False))
    gone = sorted(before["scene_splits"])[1]
    (root / gone / f"scenario_{gone}.parquet").unlink()
    after_dir = ensure_dataset(compose("precompute", over + [f"data.store.dir={tmp_path}/after"]), progress=False)
    after = read_manifest(after_dir)
    assert after["skipped_scenes"] == {gone: f"{root / gone}: no scenario_{gone}.parquet"}
    assert after["scene_splits"] == {k: v for k, v in before["scene_splits"].items() if k != gone}
    with pytest.raises(DatasetErrors, match="1 of 4 scenes were skipped"):
        ensure_dataset(compose("precompute", over + [f"data.store.dir={tmp_path}/after", "data.strict=true"]))


def test_precompute_goes_on_past_a_broken_scenario_and_strict_stops(tmp_path, av2_dir):
    root = tmp_path / "av2"
    shutil.copytree(av2_dir, root, ignore=shutil.ignore_patterns("*.md"))
    broken = sorted(p.name for p in root.iterdir())[0]
    (root / broken / f"scenario_{broken}.parquet").write_bytes(b"PAR1 garbage")
    common = ["data=av2", f"data.root={root}", "raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1",
              f"hydra.run.dir={tmp_path}/h"]
    r = cli("precompute.py", *common, "data.max_failed_fraction=0.5")
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1 scenes skipped" in r.stdout and broken in r.stdout
    r = cli("precompute.py", *common, "data.strict=true")
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 2 and last.startswith("error: ") and "1 of 4 scenes were skipped (data.strict=true)" in last
    assert f"{broken}: AV2FormatError" in last and "Traceback" not in r.stderr


def test_a_dataset_without_training_samples_is_an_error_not_a_success(tmp_path, av2_dir):
    run = tmp_path / "run"
    cfg = train_cfg(run, tmp_path / "data", "data=av2", f"data.root={av2_dir}", "horizon=100",
                    "data.split.official=false")
    with pytest.raises(ValueError, match=r"the train and val splits of this dataset hold no samples"):
        train(cfg)
    assert not (run / "train_metrics.json").exists() and not (run / "checkpoints").exists()


# --- datasets that repair themselves --------------------------------------------------------------------

def _shards(out):
    return {p.name: p.read_bytes() for p in sorted(out.glob("*.shard"))}


def test_verify_repairs_corrupt_and_missing_shards_and_a_corrupt_manifest(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds", "data.store.scenes_per_shard": 1})
    out = ensure_dataset(compose("precompute", over), progress=False)
    clean, manifest = _shards(out), read_manifest(out)
    names = sorted(clean)
    blob = bytearray(clean[names[0]])
    blob[len(MAGIC) + 10] ^= 0xFF                     # one raster byte flipped
    (out / names[0]).write_bytes(bytes(blob))
    (out / names[1]).unlink()                         # one shard gone
    (out / "manifest.json").write_text('{"complete": tr')   # the manifest cut short
    with pytest.raises(ShardError, match="corrupt manifest.*python src/precompute.py verify=true"):
        read_manifest(out)
    r = cli("precompute.py", *over, "verify=true", f"hydra.run.dir={tmp_path}/h")
    assert r.returncode == 0, r.stderr[-2000:]
    assert _shards(out) == clean
    repaired = read_manifest(out)
    assert repaired["verified"]["re_rendered"] == sorted(names[:2])
    assert repaired["shards"] == manifest["shards"] and repaired["splits"] == manifest["splits"]


def test_overwrite_really_rebuilds(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds"})
    out = ensure_dataset(compose("precompute", over), progress=False)
    clean = _shards(out)
    for p in out.glob("*.shard"):
        os.utime(p, (0, 0))                            # as if written in 1970
    (out / "stray.txt").write_text("left by someone")
    ensure_dataset(compose("precompute", over + ["overwrite=true"]), progress=False)
    assert all(p.stat().st_mtime > 1e9 for p in out.glob("*.shard")) and _shards(out) == clean
    assert not (out / "stray.txt").exists()


def test_resume_after_a_crash_checks_every_raster(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds", "data.store.scenes_per_shard": 1})
    out = ensure_dataset(compose("precompute", over), progress=False)
    clean = _shards(out)
    m = read_manifest(out)
    (out / "manifest.json").write_text(json.dumps({**m, "complete": False}))   # as a killed run leaves it
    name = sorted(clean)[2]
    blob = bytearray(clean[name])
    blob[len(MAGIC) + 3] ^= 0x01                      # the footer and metadata are intact, a raster is not
    (out / name).write_bytes(bytes(blob))
    ensure_dataset(compose("precompute", over), progress=False)
    assert _shards(out) == clean


# --- config errors surface before any work ------------------------------------------------------------

@pytest.mark.parametrize("override,message", [
    ("loss.distance.threshold_deg=200", r"loss.distance.threshold_deg must be in \[0, 180\]"),
    ("raster.actor_position=[1.5,0.5]", r"raster.actor_position must be two fractions"),
    ("data.validation.on_error=ignore", "data.validation.on_error must be one of skip_scene|drop"),
    ("data.max_scenes=0", "data.max_scenes must be >= 1"),
])
def test_config_errors_come_before_any_precompute(tmp_path, override, message):
    data = tmp_path / "data"
    with pytest.raises(ValueError, match=message):
        train(train_cfg(tmp_path / "run", data, override, "logger=none"))
    assert not data.exists()                          # nothing was precomputed


@pytest.mark.parametrize("experiment", ["cpu_small", "lane_following", "paper"])
@pytest.mark.parametrize("data", ["synthetic", "av2", "debug"])
def test_every_preset_combines_with_every_source(tmp_path, av2_dir, experiment, data):
    from mtp.run.builders import build_source

    over = [f"experiment={experiment}", f"data={data}", f"paths.run_dir={tmp_path}"]
    over += [f"data.root={av2_dir}"] if data == "av2" else []
    cfg = compose("train", over)
    spec = dataset_spec(cfg)
    assert isinstance(spec, DatasetSpec) and spec.max_scenes == (None if experiment == "paper" else 60)
    assert build_source(cfg.data).scene_ids()


def test_the_debug_world_is_strict():
    """The tests' data fails on any skipped scene (data.strict=true), so nothing is lost silently."""
    assert compose("precompute", DEBUG).data.strict is True


def test_precompute_cli_strict_exit_code_is_not_zero(tmp_path):
    """A run whose scenes all fail ends non-zero with one line, under the default settings too."""
    env_root = tmp_path / "av2"
    scene = env_root / "00000000-0000-0000-0000-000000000000"
    scene.mkdir(parents=True)
    (scene / "scenario_00000000-0000-0000-0000-000000000000.parquet").write_bytes(b"not parquet")
    (scene / "log_map_archive_00000000-0000-0000-0000-000000000000.json").write_text("{}")
    r = subprocess.run([sys.executable, str(ROOT / "src" / "precompute.py"), "data=av2", f"data.root={env_root}",
                        "raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1", f"hydra.run.dir={tmp_path}/h"],
                       capture_output=True, text=True, timeout=120, env={**os.environ})
    assert r.returncode == 2 and "1 of 1 scenes were skipped" in r.stderr.strip().splitlines()[-1]
