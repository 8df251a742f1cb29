"""Hostile inputs and faults, fast cases (docs/RELIABILITY.md lists the promises; the long drill is
benchmarks/fault_drill.py): checkpoints that would run code, bad numbers in scenes, missing and
broken files, corrupted shards, interrupted runs, config errors that must surface before any work."""
import itertools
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

import faults
from conftest import DEBUG, ROOT, cli, compose, debug_overrides, eval_cfg, train_cfg, user_error
from faults import Payload
from mtp.data.precompute import DatasetErrors, DatasetSpec, check_failures, precompute
from mtp.data.scene import LaneSegment
from mtp.data.sources.synthetic import SyntheticSource
from mtp.data.store import MAGIC, ShardError, read_manifest
from mtp.data.validate import SceneError, ValidationConfig, validate_scene
from mtp.run.builders import ensure_dataset
from mtp.run.configs import dataset_spec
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
        from mtp.run.builders import build_fallback
        from mtp.run.checkpoints import load_checkpoint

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
    if where == "model.loss":   # the command line once (each start costs ~10 s of imports): one short line
        r = cli("eval.py", f"ckpt_path={bad}", f"paths.output_dir={tmp_path}")
        line = r.stderr.strip().splitlines()[-1]
        assert r.returncode == 2 and len(line.replace(str(bad), "<ckpt>")) < 400 and "refusing to build" in r.stderr
    assert not marker.exists()


def _entry_points(tmp_path, data_dir, tiny_ckpt) -> dict:
    """Every way a checkpoint is opened, each taking the checkpoint's path: eval, predict, visualize
    and export (their functions, with the configs their scripts compose), the Python API and the
    lane-following fallback."""
    from omegaconf import open_dict

    from mtp.run.builders import build_fallback
    from mtp.run.checkpoints import load_checkpoint
    from mtp.run.export import export
    from mtp.run.predict import Predictor, predict
    from mtp.run.visualize import visualize

    run = lambda name: [f"paths.run_dir={tmp_path / name}", f"paths.data_dir={data_dir}"]  # noqa: E731
    configs = {"eval": (evaluate, eval_cfg(tmp_path / "e", data_dir, "ckpt_path=x")),
               "predict": (predict, compose("predict", ["ckpt_path=x", "evaluation.num_workers=0", *run("p")])),
               "visualize": (visualize, compose("visualize", ["ckpt_path=x", "scene=synth-000001", *run("v")])),
               "export": (export, compose("export", ["ckpt_path=x", "format=torchscript", *run("x")]))}

    def call(fn, cfg):
        def go(path):
            with open_dict(cfg):
                cfg.ckpt_path = str(path)
            fn(cfg)
        return go

    out = {name: call(fn, cfg) for name, (fn, cfg) in configs.items()}
    out["Predictor.from_checkpoint"] = lambda path: Predictor.from_checkpoint(path)
    out["evaluation.lane_fallback"] = lambda path: build_fallback(str(path), load_checkpoint(tiny_ckpt)[1])
    return out


def test_checkpoint_gadgets_are_refused_through_every_entry_point(tmp_path, shared_data_dir, tiny_ckpt):
    """Issue 23's gadgets: module attributes mtp re-exports (np.load, torch.load, Path, shutil) and
    mtp's own side-effecting functions, hidden in the loss label, the head, a metric, the data source,
    the backbone or the loss, from a weights-only-clean checkpoint. Every one is refused by every
    entry point before anything is built, naming the key; no marker file appears, no folder empties."""
    marker = tmp_path / "MARKER"
    config = torch.load(tiny_ckpt, weights_only=True)["mtp_config"]
    gadgets = faults.gadgets(tmp_path, marker, tiny_ckpt)
    entries = _entry_points(tmp_path, shared_data_dir, tiny_ckpt)
    not_refused = []
    for i, (name, node) in enumerate(gadgets.items()):
        for j, (entry, open_ckpt) in enumerate(entries.items()):
            where = faults.PLACES[(i + j) % len(faults.PLACES)]
            bad = faults.checkpoint_with_config(tiny_ckpt, tmp_path / f"g{i}-{j}.ckpt",
                                                faults.place(config, where, node))
            try:
                open_ckpt(bad)
            except UnsafeCheckpoint as e:
                line = str(e)
                if "\n" in line or not faults.named(where, line) or "nothing was run" not in line:
                    not_refused.append(f"{name} in {where} via {entry}: unclear refusal: {line}")
            except Exception as e:   # anything else means it got past the check
                not_refused.append(f"{name} in {where} via {entry}: {type(e).__name__}: {e}")
            else:
                not_refused.append(f"{name} in {where} via {entry}: accepted")
    assert not not_refused, "\n".join(not_refused)
    assert not faults.harmed(marker, tmp_path)


def test_every_gadget_is_refused_in_every_place(tmp_path, tiny_ckpt):
    from mtp.run.checkpoints import load_checkpoint

    marker = tmp_path / "MARKER"
    config = torch.load(tiny_ckpt, weights_only=True)["mtp_config"]
    for name, node in faults.gadgets(tmp_path, marker, tiny_ckpt).items():
        for where in faults.PLACES:
            bad = faults.checkpoint_with_config(tiny_ckpt, tmp_path / "g.ckpt", faults.place(config, where, node))
            with pytest.raises(UnsafeCheckpoint, match="refusing") as e:
                load_checkpoint(bad)
            assert faults.named(where, str(e.value)), (name, where, str(e.value))
    assert not faults.harmed(marker, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("script", ["eval.py", "predict.py", "visualize.py", "export.py"])
def test_a_gadget_in_a_label_ends_every_script_with_one_line(tmp_path, tiny_ckpt, script):
    """Hidden in model.loss.label, the gadget once left eval, predict and export at rc=0 with normal output."""
    marker = tmp_path / "MARKER"
    config = torch.load(tiny_ckpt, weights_only=True)["mtp_config"]
    node = faults.gadgets(tmp_path, marker, tiny_ckpt)["atomic_write_text"]
    bad = faults.checkpoint_with_config(tiny_ckpt, tmp_path / "bad.ckpt",
                                        faults.place(config, "model.loss.label", node))
    extra = {"visualize.py": ["scene=synth-000001"], "export.py": ["format=torchscript"]}.get(script, [])
    r = cli(script, f"ckpt_path={bad}", f"paths.output_dir={tmp_path}", *extra)
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 2 and "Traceback" not in r.stderr and last.startswith(f"error: {bad}: refusing")
    assert faults.named("model.loss.label", last) and len(last) < 500
    assert not faults.harmed(marker, tmp_path)


def test_our_own_configs_pass_the_check_and_build(tmp_path):
    """Every option of every group a checkpoint saves passes check_targets, and the model a checkpoint
    of each loss and backbone would rebuild builds from the saved (plain) config."""
    from conftest import options
    from omegaconf import OmegaConf

    from mtp.run.builders import build_model, run_config
    from mtp.run.checkpoints import check_targets

    roots = {"av2": "../shared/data/av2-forecasting", "waymo": "x", "scenarionet": "x", "interaction": "x"}
    runs = [[f"{group}={name}"] + ([f"data.root={roots[name]}"] if group == "data" and name in roots else [])
            for group in ("loss", "backbone", "data", "experiment", "method", "baseline", "trainer", "logger",
                          "ablation") for name in options(group)]
    runs += [["experiment=lane_following", "raster.followed_lane=channel", "raster.channels=4"], ["debug=tiny"]]
    for over in runs:
        over = [("+" + o) if o.startswith("ablation=") else o for o in over] + (
            ["data.root=x"] if over in (["experiment=interaction"], ["experiment=interaction_lf"],
                                        ["experiment=interpret"]) else [])
        check_targets(run_config(compose("train", [f"paths.run_dir={tmp_path}", *over])), " ".join(over))
    for loss, backbone in [(loss, "tiny_cnn") for loss in options("loss")] + [("mtp_angle", "mobilenetv2_050")]:
        saved = OmegaConf.create(run_config(compose("train", ["debug=tiny", f"paths.run_dir={tmp_path}",
                                                              f"loss={loss}", f"backbone={backbone}"])))
        check_targets(OmegaConf.to_container(saved), loss)
        assert build_model(saved).loss.__class__.__name__.endswith("Loss")


def test_files_that_are_no_checkpoint_give_one_line_errors(tmp_path, shared_data_dir, tiny_ckpt):
    text = tmp_path / "notes.ckpt"
    text.write_text("hello, I am not a checkpoint\n")
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(tiny_ckpt.read_bytes()[:5000])
    opcode = tmp_path / "opcode.ckpt"          # 'n' is no pickle opcode: not readable, not "unsafe"
    opcode.write_text("not a checkpoint")
    for path in (text, cut, opcode):
        with pytest.raises(ValueError, match="not a readable checkpoint") as e:
            evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={path}"))
        assert not isinstance(e.value, UnsafeCheckpoint)
        if path is not cut:                   # the script's one line (the cut file gives the same in-process)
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


def test_last_checkpoint_every_few_minutes_mid_epoch(tmp_path, shared_data_dir, monkeypatch):
    """``callbacks.checkpoint.last_every_minutes``: with no validation in the epoch, a run killed at step 15
    leaves ``last.ckpt`` at step 10 (its clock looked at every 10 steps, always due here) and resumes there to
    the same weights as a run that never stopped; off (null), the killed run leaves none."""
    from mtp.run import callbacks

    clock = itertools.count(0, 3600)                           # an hour of wall time between looks
    monkeypatch.setattr(callbacks, "monotonic", lambda: next(clock))
    common = ["trainer.limit_val_batches=0", "trainer.limit_train_batches=40", "trainer.max_steps=20",
              "logger=none", "callbacks.checkpoint.last_every_minutes=10"]
    train(train_cfg(tmp_path / "straight", shared_data_dir, *common))
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(train_cfg(tmp_path / "killed", shared_data_dir, *common,
                        f"+callbacks.crash={{_target_: {__name__}.CrashAt, step: 15}}"))
    mid = torch.load(tmp_path / "killed" / "checkpoints" / "last.ckpt", weights_only=True)
    assert mid["global_step"] == 10 and mid["epoch"] == 0
    train(train_cfg(tmp_path / "killed", shared_data_dir, *common))
    a, b = (torch.load(tmp_path / d / "checkpoints" / "last.ckpt", weights_only=True) for d in ("straight", "killed"))
    assert a["global_step"] == b["global_step"] == 20
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(train_cfg(tmp_path / "off", shared_data_dir, *common[:-1], "callbacks.checkpoint.last_every_minutes=null",
                        f"+callbacks.crash={{_target_: {__name__}.CrashAt, step: 15}}"))
    assert not (tmp_path / "off" / "checkpoints" / "last.ckpt").exists()


@pytest.mark.parametrize("value", ["0", "-1", "true", "ten"])
def test_last_every_minutes_must_be_positive(value):
    from mtp.run.callbacks import ModelCheckpoint

    with pytest.raises(ValueError, match=r"callbacks\.checkpoint\.last_every_minutes must be a positive number"):
        ModelCheckpoint(last_every_minutes={"0": 0, "-1": -1, "true": True, "ten": "ten"}[value])


def test_auto_resume_continues_the_csv_log(tmp_path, shared_data_dir):
    import csv

    run = tmp_path / "run"
    common = ["trainer.limit_val_batches=1", "trainer.log_every_n_steps=1",
              "+callbacks.checkpoint.every_n_train_steps=2"]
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
    from mtp.run.configs import plain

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
    assert not m["skipped_scenes"] and m["dropped_samples"] == {}
    assert m["dropped_elements"] == {"lanes": {"centerline: non-finite": 1}}      # by kind, field and reason


@pytest.mark.parametrize("what,message,counted", [
    ("far", r"track 0: position has a coordinate of 1e\+30 m", "position: out of range"),
    ("fast", r"track 1: velocity of 1e\+09 m/s", "velocity: too fast"),
])
def test_absurd_track_values_are_named(what, message, counted):
    world = BrokenWorld("synth-000001", what, num_scenes=5, seed=3, duration_s=9.0, warmup_s=6.0, grid=(3, 3))
    scene = world.load("synth-000001")
    with pytest.raises(SceneError, match=f"scene synth-000001: {message}"):
        validate_scene(scene)
    kept, report = validate_scene(scene, ValidationConfig(on_error="drop"))
    row = 0 if what == "far" else 1
    assert report["dropped"] == {"tracks": {counted: 1}} and not kept.tracks.valid[row].any()
    assert kept.tracks.valid.sum() == scene.tracks.valid.sum() - scene.tracks.valid[row].sum()


def test_a_scenario_without_its_parquet_is_counted_and_moves_no_split(tmp_path, av2_dir):
    root = tmp_path / "av2"
    shutil.copytree(av2_dir, root, ignore=shutil.ignore_patterns("*.md"))
    # ratios 6:1:1 leave no split of these 4 (and 3) scenes empty, so the small-set rule moves none
    # (docs/DATA.md); with 3:1:1 the hash puts none of them in train and the rule fills it
    over = ["data=av2", f"data.root={root}", "raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1",
            "data.split.official=false", "data.max_failed_fraction=0.5", "data.split.ratios=[6,1,1]"]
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


def test_overwrite_really_rebuilds_and_removes_only_mtp_files(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds"})
    out = ensure_dataset(compose("precompute", over), progress=False)
    clean = _shards(out)
    for p in out.glob("*.shard"):
        os.utime(p, (0, 0))                            # as if written in 1970
    (out / "stray.txt").write_text("left by someone")
    (out / "notes").mkdir()
    (out / "notes" / "a.txt").write_text("mine")
    (out / ".x.tmp-1").write_text("named like a temp file, but not one of ours")
    (out / f".{sorted(clean)[0]}.tmp-77").write_bytes(b"ours: a killed run's temp file")
    ensure_dataset(compose("precompute", over + ["overwrite=true"]), progress=False)
    assert all(p.stat().st_mtime > 1e9 for p in out.glob("*.shard")) and _shards(out) == clean
    assert (out / "stray.txt").read_text() == "left by someone" and (out / "notes" / "a.txt").read_text() == "mine"
    assert (out / ".x.tmp-1").exists() and not (out / f".{sorted(clean)[0]}.tmp-77").exists()


def _user_folder(tmp_path) -> pathlib.Path:
    mine = tmp_path / "mine"
    (mine / "sub").mkdir(parents=True)
    (mine / "sub" / "thesis.tex").write_text("years of work")
    (mine / "photo.png").write_bytes(b"\x89PNG")
    return mine


def _tree(folder) -> dict:
    return {str(p.relative_to(folder)): p.read_bytes() if p.is_file() else None for p in sorted(folder.rglob("*"))}


@pytest.mark.parametrize("manifest", [None, '{"config_hash": null, "complete": true}', "not json {", "[1, 2]",
                                      '{"format": "something-else"}'])
@pytest.mark.parametrize("flag", [[], ["overwrite=true"], ["verify=true"]])
def test_a_folder_mtp_did_not_make_is_never_changed(tmp_path, manifest, flag):
    """data.store.dir=<a folder of mine>: refused in one line that lists what is there and suggests no
    destructive option, with and without overwrite / verify; every file and sub-folder stays."""
    mine = _user_folder(tmp_path)
    if manifest is not None:
        (mine / "manifest.json").write_text(manifest)
    before = _tree(mine)
    over = debug_overrides(tmp_path, **{"data.store.dir": mine}) + flag
    with user_error(r"mine.*not a dataset mtp made \(.*(photo\.png|manifest\.json).*choose another data\.store\.dir")\
            as e:
        ensure_dataset(compose("precompute", over), progress=False)
    assert "overwrite" not in str(e.value) and "verify" not in str(e.value)
    assert _tree(mine) == before


def test_a_foreign_file_named_like_a_shard_is_never_replaced(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds"})
    out = ensure_dataset(compose("precompute", over), progress=False)
    name = sorted(_shards(out))[0]
    (out / name).write_text("a file of mine that happens to carry this name")
    m = read_manifest(out)
    (out / "manifest.json").write_text(json.dumps({**m, "complete": False}))    # an interrupted run, resumed
    for flag in ([], ["verify=true"]):
        with user_error(rf"{name}: not a shard mtp wrote.*mtp will not replace a file it did not make"):
            ensure_dataset(compose("precompute", over + flag), progress=False)
        assert (out / name).read_text().startswith("a file of mine")


def test_a_dataset_of_another_config_names_overwrite_as_replacing_only_its_own_files(tmp_path):
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds"})
    ensure_dataset(compose("precompute", over), progress=False)
    with user_error(r"holds an mtp dataset of another config .*overwrite=true to replace that dataset \(its manifest "
                    r"and shards only\)"):
        ensure_dataset(compose("precompute", over + ["data.source.num_scenes=4"]), progress=False)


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
    ("threads=0", r"threads must be a number of CPU threads >= 1 or null"),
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


# --- nothing vanishes: a bad number at a step a reader calls valid is counted or skips its scene -----------

def _reader_case(kind, tmp_path):
    """(data overrides, scene id, track id, the source's field name) of a real scene with a NaN heading
    at a valid step, written by tests/faults.py into ``tmp_path/<kind>``."""
    from conftest import sample_data

    root = tmp_path / kind
    root.mkdir()
    if kind == "av2":
        sid, tid = faults.av2_with_nan(sample_data("av2-forecasting"), root)
        return ["data=av2", f"data.root={root}"], sid, tid, "heading"
    if kind == "waymo":
        sid, tid = faults.womd_with_nan(sample_data("womd") / "motion_data_one_scenario.tfrecord",
                                        root / "nan.tfrecord")
        return ["data=waymo", f"data.root={root}"], sid, tid, "states.heading"
    src = sample_data("nuscenes-scenarionet") / "sd_nuscenes_v1.0-mini_scene-0553.pkl"
    sid, tid = faults.scenarionet_with_nan(src, root / src.name)
    return ["data=scenarionet", f"data.root={root}"], sid, tid, "state.heading"


@pytest.mark.parametrize("kind", ["av2", "waymo", "scenarionet"])
def test_a_nan_at_a_valid_step_is_never_silently_invalid(tmp_path, kind):
    """AV2, WOMD and ScenarioNet alike: a NaN heading at a step the file marks valid reaches validation
    (the readers once marked such steps invalid, and samples vanished with nothing counted). By default
    the scene is skipped with the track and the file's field named; with on_error=drop the track goes
    and the manifest counts it under the source's field name and the reason."""
    data, sid, tid, field = _reader_case(kind, tmp_path)
    common = data + ["raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1", "data.split.official=false",
                     "data.max_failed_fraction=1.0"]
    skipped = read_manifest(ensure_dataset(compose("precompute", common), progress=False))
    assert list(skipped["skipped_scenes"]) == [sid]
    reason = skipped["skipped_scenes"][sid]
    assert f"track {tid}: heading" in reason and "not finite at 1 valid steps" in reason
    assert field == "heading" or f"heading ({field})" in reason
    dropped = read_manifest(ensure_dataset(compose("precompute", common + ["data.validation.on_error=drop"]),
                                           progress=False))
    assert not dropped["skipped_scenes"] and dropped["scenes"]["used"] == dropped["scenes"]["asked"]
    assert dropped["dropped_elements"] == {"tracks": {f"{field}: non-finite": 1}}
    assert sum(s["samples"] for s in dropped["splits"].values()) > 0


@pytest.mark.parametrize("kind", ["av2", "waymo", "scenarionet"])
def test_duplicated_track_rows_are_refused_or_counted(tmp_path, kind):
    """Two rows of one (track, step): AV2 rows repeated (30 m off), a WOMD id given to two tracks, a
    ScenarioNet track under "7" and 7. The scene is skipped naming the track and the source's field, or
    with on_error=drop the tracks go, counted; never a silent replacement."""
    from conftest import sample_data

    root = tmp_path / kind
    root.mkdir()
    if kind == "av2":
        sid, tid = faults.av2_with_duplicates(sample_data("av2-forecasting"), root)
        data, field, tracks = ["data=av2"], "track_id/timestep", 1
    elif kind == "waymo":
        sid, tid = faults.womd_with_duplicates(sample_data("womd") / "motion_data_one_scenario.tfrecord",
                                               root / "dup.tfrecord")
        data, field, tracks = ["data=waymo"], "tracks[].id", 2
    else:
        src = sample_data("scenarionet-waymo") / "sd_waymo_v1.2_eb4b91b10ca94ff2.pkl"     # numeric track ids
        sid, tid = faults.scenarionet_with_duplicates(src, root / src.name)
        data, field, tracks = ["data=scenarionet"], "tracks.<id>", 2
    common = data + [f"data.root={root}", "raster=debug", f"paths.data_dir={tmp_path}/data", "workers=1",
                     "data.split.official=false", "data.max_failed_fraction=1.0"]
    skipped = read_manifest(ensure_dataset(compose("precompute", common), progress=False))
    assert list(skipped["skipped_scenes"]) == [sid]
    assert f"track {tid}: rows ({field}) has" in skipped["skipped_scenes"][sid]
    assert "duplicated rows" in skipped["skipped_scenes"][sid]
    dropped = read_manifest(ensure_dataset(compose("precompute", common + ["data.validation.on_error=drop"]),
                                           progress=False))
    assert not dropped["skipped_scenes"]
    assert dropped["dropped_elements"]["tracks"] == {f"{field}: duplicated": tracks}


def test_a_rerun_checks_the_shards_before_it_vouches(tmp_path):
    """A complete dataset with a shard missing, cut short or of another size is not vouched for by a
    plain rerun: it says which and names verify=true, which repairs it."""
    over = debug_overrides(tmp_path, **{"data.store.dir": tmp_path / "ds", "data.store.scenes_per_shard": 1})
    out = ensure_dataset(compose("precompute", over), progress=False)
    clean = _shards(out)
    names = sorted(clean)
    for damage in ("delete", "truncate", "append"):
        path = out / names[1]
        if damage == "delete":
            path.unlink()
        elif damage == "truncate":
            path.write_bytes(clean[names[1]][:-5])
        else:
            path.write_bytes(clean[names[1]] + b"\0")
        with pytest.raises(ShardError, match=rf"marked complete but 1 of {len(names)} shards do not match.*"
                                             rf"{names[1]}.*verify=true"):
            ensure_dataset(compose("precompute", over), progress=False)
        if damage == "delete":
            r = cli("precompute.py", *over, f"hydra.run.dir={tmp_path}/h")
            assert r.returncode == 2 and "verify=true" in r.stderr.strip().splitlines()[-1]
            with pytest.raises(ShardError, match="verify=true"):           # evaluating on it is refused too
                evaluate(eval_cfg(tmp_path / "e", tmp_path, "baseline=cv", *DEBUG, f"shard_dir={out}"))
        ensure_dataset(compose("precompute", over + ["verify=true"]), progress=False)
        assert _shards(out) == clean


# --- the smaller ones -------------------------------------------------------------------------------

@pytest.mark.parametrize("override,message", [
    ("data.store.codec=jpeg", r"data.store.codec must be one of raw, zlib, png \(all lossless\), got 'jpeg'"),
    ("model.optimizer.lr=-1", r"model.optimizer: Invalid learning rate: -1"),
    ("+model.optimizer.betas=[1.5,0.9]", r"model.optimizer: Invalid beta parameter at index 0: 1.5"),
    ("model/scheduler=cosine +model.scheduler.step_size=2",                    # e.g. a preset's StepLR setting
     r"model.scheduler: .*unexpected keyword argument 'step_size' .*~model.scheduler.<key>"),
])
def test_store_and_optimizer_settings_are_checked_before_precompute(tmp_path, override, message):
    data = tmp_path / "data"
    with pytest.raises(ValueError, match=message):
        train(train_cfg(tmp_path / "run", data, *override.split(), "logger=none", "trainer.max_steps=1"))
    assert not data.exists()
    if "codec" in override:
        r = cli("precompute.py", *DEBUG, override, f"paths.data_dir={data}", f"hydra.run.dir={tmp_path}/h")
        assert r.returncode == 2 and "data.store.codec must be one of" in r.stderr and not data.exists()


def test_auto_resume_after_a_crash_leaves_no_duplicate_csv_rows(tmp_path, shared_data_dir):
    """A run that died after logging rows past its last checkpoint, resumed: every (step, metric)
    row appears once, and the steps run on without a gap."""
    import collections
    import csv

    run = tmp_path / "run"
    common = ["trainer.limit_val_batches=1", "trainer.log_every_n_steps=1", "trainer.val_check_interval=3",
              "+callbacks.checkpoint.every_n_train_steps=3", "trainer.max_steps=10"]
    with pytest.raises(RuntimeError, match="simulated crash"):
        train(train_cfg(run, shared_data_dir, *common, f"+callbacks.crash={{_target_: {__name__}.CrashAt, step: 8}}"))
    assert torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)["global_step"] == 6
    logged = {int(float(r["step"])) for r in csv.DictReader(open(run / "metrics.csv")) if r.get("train/loss")}
    assert max(logged) >= 6                        # rows past the checkpoint were written before the crash
    train(train_cfg(run, shared_data_dir, *common))
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    seen = collections.Counter((r["step"], k) for r in rows for k, v in r.items() if v and k not in ("step", "epoch"))
    assert [k for k, n in seen.items() if n > 1] == []
    assert sorted({int(float(r["step"])) for r in rows if r.get("train/loss")}) == list(range(10))


def test_format_av2_on_a_source_without_focal_tracks_says_why(tmp_path, tiny_ckpt):
    from conftest import sample_data
    from mtp.run.predict import predict

    cfg = compose("predict", [f"ckpt_path={tiny_ckpt}", "data=scenarionet",
                              f"data.root={sample_data('nuscenes-scenarionet')}", "split=all", "format=av2",
                              f"paths.run_dir={tmp_path}", "evaluation.num_workers=0"])
    with pytest.raises(ValueError, match=r"format=av2 predicts each scenario's focal track, but the scenes of this "
                                         r"source \(scenarionet.*mark no focal track.*actors=scored"):
        predict(cfg)
    assert not (tmp_path / "predictions.parquet").exists()


@pytest.mark.parametrize("protocol", [0, 1, 2, 4, 5])
def test_data_pickles_of_every_protocol_load_and_gadgets_stay_refused(tmp_path, protocol):
    import pickle

    from mtp.data.sources.safe_pickle import UnsafePickle, load_data_pickle

    data = {"tracks": {"a": {"state": {"position": np.arange(6.0).reshape(3, 2)}}}, "names": ["x", ("y", 2)],
            "raw": b"\x00\xff", "set": {1, 2}, "f": np.float32(1.5)}
    ok = tmp_path / "ok.pkl"
    ok.write_bytes(pickle.dumps(data, protocol=protocol))
    out = load_data_pickle(ok)      # protocol <= 2: __builtin__ names and _codecs.encode, mapped as pickle maps them
    assert np.array_equal(out["tracks"]["a"]["state"]["position"], data["tracks"]["a"]["state"]["position"])
    assert out["names"] == data["names"] and out["raw"] == data["raw"] and out["set"] == {1, 2}
    marker = tmp_path / "MARKER"
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(pickle.dumps({"tracks": Payload(marker)}, protocol=protocol))
    with pytest.raises(UnsafePickle, match=rf"{bad}: refused to load"):
        load_data_pickle(bad)

    class Rot13:
        def __reduce__(self):
            import codecs
            return (codecs.encode, ("abc", "rot13"))
    bad.write_bytes(pickle.dumps([Rot13()], protocol=protocol))
    with pytest.raises(UnsafePickle, match=rf"{bad}: refused to load"):
        load_data_pickle(bad)
    assert not marker.exists()


def test_small_worlds_fill_every_split():
    """The first 7 synthetic scenes all hash to train; from 3 scenes on, every split gets one (the
    scenes nearest the empty splits' intervals move), and a large set is exactly the plain hash."""
    from mtp.data.splits import SPLITS, _unit_hash, assign_splits

    ids = [f"synth-{i:06d}" for i in range(60)]
    plain = {s: SPLITS[min(int(np.searchsorted([0.6, 0.8, 1.0], _unit_hash(0, s), side="right")), 2)] for s in ids}
    assert all(plain[s] == "train" for s in ids[:7])
    assert assign_splits(ids) == plain
    for n in range(3, 12):
        splits = assign_splits(ids[:n])
        assert set(splits.values()) == set(SPLITS), (n, splits)
        moved = [s for s in ids[:n] if splits[s] != plain[s]]
        assert len(moved) <= 2
    assert set(assign_splits(ids[:2]).values()) == {"train"}                  # fewer than 3: left as hashed
    assert set(assign_splits(ids[:5], ratios=(1, 0, 1)).values()) == {"train", "test"}   # a zero ratio stays empty


def test_too_few_scenes_say_the_split_is_the_cause(tmp_path):
    data = tmp_path / "data"
    with pytest.raises(ValueError, match=r"val split of this dataset holds no scenes: the split by scene "
                                         r"\(data.split.*from 2 usable scenes; use at least 3 scenes"):
        train(train_cfg(tmp_path / "run", data, "data.source.num_scenes=2", "data.split.seed=0", "logger=none"))
    result = train(train_cfg(tmp_path / "six", data, "data.source.num_scenes=6", "data.split.seed=0",
                             "trainer.max_steps=1", "trainer.limit_val_batches=1", "logger=none"))
    assert result["complete"]


# --- a checkpoint decides the model, not the work ---------------------------------------------------

def _saved(tiny_ckpt) -> dict:
    return torch.load(tiny_ckpt, weights_only=True)


def test_weights_that_do_not_fit_are_one_line_naming_the_tensor(tmp_path, shared_data_dir, tiny_ckpt):
    """A wrong shape, an extra tensor, an int key, no state_dict: one line naming the tensor (or the
    missing weights) for eval, resume and init_from alike, before any work."""
    ckpt = _saved(tiny_ckpt)
    state = ckpt["state_dict"]
    name = next(k for k in state if k.startswith("head.") and state[k].ndim == 2)
    cases = {"shape": ({**state, name: state[name][:1]}, rf"{name} is \(1, \d+\) in the checkpoint, \(\d+, \d+\) in "
                                                         r"the model"),
             "extra": ({**state, "head.rogue": torch.zeros(2)}, r"unexpected head\.rogue"),
             "int_key": ({**state, 7: torch.zeros(1)}, r"state_dict key 7 is not a tensor name"),
             "none": (None, r"no state_dict \(the model's weights\)")}
    tiny = ["trainer.limit_val_batches=1", "logger=none", "loss=mtp_disp", "modes=2"]
    for case, (weights, match) in cases.items():
        bad = _ckpt_with(tiny_ckpt, tmp_path, f"{case}.ckpt", state_dict=weights)
        if weights is None:
            bad = tmp_path / "none.ckpt"
            torch.save({k: v for k, v in ckpt.items() if k != "state_dict"}, bad)
        with user_error(rf"{bad}: .*{match}" if case != "none" else rf"{bad}: {match}"):
            evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={bad}"))
        with user_error(match):                                   # resume
            train(train_cfg(tmp_path / f"r-{case}", shared_data_dir, "trainer.max_steps=4", *tiny, f"ckpt_path={bad}"))
        assert not (tmp_path / f"r-{case}" / "checkpoints").exists()
        if case in ("int_key", "none"):                           # init_from takes what fits; these cannot be read
            with user_error(rf"init_from: {bad}: {match}"):
                train(train_cfg(tmp_path / f"i-{case}", shared_data_dir, "trainer.max_steps=4", *tiny,
                                f"init_from={bad}"))


def test_absurd_sizes_and_deep_nesting_in_a_saved_config_are_refused_naming_the_key(tmp_path, shared_data_dir,
                                                                                    tiny_ckpt):
    config = _saved(tiny_ckpt)["mtp_config"]
    deep = node = {}
    for _ in range(200):
        node["x"] = {}
        node = node["x"]
    cases = {"raster.size=1000000": {**config, "raster": {**config["raster"], "size": 10 ** 6}},
             r"model.head.hidden=\[10000000\]": {**config, "model": {**config["model"], "head": {
                 **config["model"]["head"], "hidden": [10 ** 7]}}},
             r"bins=10000000000": {**config, "model": {**config["model"], "metrics": {"calib": {"bins": 10 ** 10}}}},
             "deep": {**config, "notes": deep}}
    for key, saved in cases.items():
        bad = _ckpt_with(tiny_ckpt, tmp_path, f"{len(key)}.ckpt", mtp_config=saved)
        match = rf"{bad}: the saved config nests deeper than 64 levels" if key == "deep" else \
            rf"{bad}: the saved config's .*{key} is beyond"
        with user_error(match):
            evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={bad}"))
    r = cli("eval.py", f"ckpt_path={bad}", f"paths.output_dir={tmp_path}")      # the deep one, as a script
    assert r.returncode == 2 and "Traceback" not in r.stderr and "nests deeper" in r.stderr.strip().splitlines()[-1]


def test_a_checkpoints_data_config_decides_no_work(tmp_path, tiny_ckpt):
    """Without data=: a million scenes, a reader root the command did not name (/), or a store.dir of
    someone else's are not the checkpoint's to decide: refused in one line before any work, or the
    shards go under this command's paths.data_dir."""
    from mtp.run.predict import predict

    config = _saved(tiny_ckpt)["mtp_config"]
    data = tmp_path / "data"
    many = _ckpt_with(tiny_ckpt, tmp_path, "many.ckpt", mtp_config={**config, "data": {
        **config["data"], "max_scenes": None, "source": {**config["data"]["source"], "num_scenes": 10 ** 6}}})
    with user_error(r"asks for 1,000,000 synthetic scenes .*more than checkpoint_data_max_scenes=5,000; name the data"):
        evaluate(eval_cfg(tmp_path / "e", data, f"ckpt_path={many}"))
    with user_error(r"asks for 1,000,000 synthetic scenes"):
        predict(compose("predict", [f"ckpt_path={many}", f"paths.run_dir={tmp_path / 'p'}", f"out={tmp_path / 'p'}",
                                    f"paths.data_dir={data}"]))
    root = _ckpt_with(tiny_ckpt, tmp_path, "root.ckpt", mtp_config={**config, "data": {
        **config["data"], "name": "scenarionet", "root": "/",
        "source": {"_target_": "mtp.data.sources.scenarionet.ScenarioNetSource", "root": "/"}}})
    with deadline(30), user_error(r"the checkpoint's data reads / \(scenarionet, its data.source.root\), a folder this "
                                  r"command did not name; name it to read it"):
        evaluate(eval_cfg(tmp_path / "e", data, f"ckpt_path={root}"))
    with deadline(30), user_error(r"reads / \(scenarionet"):
        predict(compose("predict", [f"ckpt_path={root}", f"paths.run_dir={tmp_path / 'p'}", f"out={tmp_path / 'p'}",
                                    f"paths.data_dir={data}"]))
    assert not data.exists()
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "keep.txt").write_text("mine")
    elsewhere = _ckpt_with(tiny_ckpt, tmp_path, "store.ckpt", mtp_config={**config, "data": {
        **config["data"], "store": {**config["data"]["store"], "dir": str(mine)}}})
    out = evaluate(eval_cfg(tmp_path / "e", data, f"ckpt_path={elsewhere}"))
    assert out["metrics"] and sorted(p.name for p in mine.iterdir()) == ["keep.txt"]
    assert any((data / "shards").iterdir())                        # made under this command's data folder


def test_a_second_training_into_a_run_folder_in_use_is_refused(tmp_path, shared_data_dir):
    """While one training holds its folder (the lock a running train.py takes), a second one into the
    same hydra.run.dir is one line, and leaves the folder as it was; once the first is gone it runs."""
    import fcntl

    from mtp.run.train import RUN_LOCK

    run = tmp_path / "run"
    run.mkdir()
    with open(run / RUN_LOCK, "a") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with user_error(rf"hydra.run.dir={run}: another training is running in this folder"):
            train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none"))
        assert sorted(p.name for p in run.iterdir()) == [RUN_LOCK]
    result = train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none"))
    assert result["global_step"] == 2
