import json
from pathlib import Path

import pytest
import torch
from conftest import DEBUG_CLI, DEBUG_RASTER, cli, train_cfg

from mtp.run.train import train


@pytest.mark.parametrize("loss,modes", [("me", 2), ("mdn", 3), ("mtp_disp", 2), ("mtp_angle", 3), ("mtp_angle", 1)])
def test_fast_dev_run_every_loss(tmp_path, shared_data_dir, loss, modes):
    cfg = train_cfg(tmp_path / "run", shared_data_dir, f"loss={loss}", f"modes={modes}", "trainer.fast_dev_run=true")
    result = train(cfg)
    assert result["global_step"] == 1
    assert torch.isfinite(torch.tensor(result["metrics"]["train/loss"]))
    assert (tmp_path / "run" / "train_metrics.json").exists()


@pytest.mark.parametrize("override,message", [
    ("modes=0", "modes must be an integer >= 1"),
    ("backbone.name=resnet9000", "unknown backbone 'resnet9000'"),
    ("ckpt_path=/nowhere/last.ckpt", "no checkpoint at '/nowhere/last.ckpt'"),
])
def test_impossible_configs_fail_clearly(tmp_path, shared_data_dir, override, message):
    cfg = train_cfg(tmp_path / "run", shared_data_dir, override, "trainer.fast_dev_run=true")
    with pytest.raises((ValueError, FileNotFoundError), match=message):
        train(cfg)


def test_raster_too_small_for_backbone(tmp_path, shared_data_dir):
    cfg = train_cfg(tmp_path / "run", shared_data_dir, "backbone=mobilenetv2_100", "raster.size=16",
                    "raster.resolution=3.75", "trainer.fast_dev_run=true")
    with pytest.raises(ValueError, match="too small for backbone 'mobilenetv2_100'"):
        train(cfg)


def test_cli_errors_are_one_line(tmp_path):
    r = cli("train.py", "modes=0", f"paths.output_dir={tmp_path}", f"paths.data_dir={tmp_path}/data")
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines()[-1] == "error: modes must be an integer >= 1 (modes=1 is STP), got 0"
    r = cli("train.py", "loss=nope", f"paths.output_dir={tmp_path}")
    assert r.returncode != 0 and "Traceback" not in r.stderr and "loss/nope" in r.stderr


def _last_ckpt(run_dir):
    return run_dir / "checkpoints" / "last.ckpt"


def test_last_ckpt_is_the_latest_state_not_the_best(tmp_path, shared_data_dir):
    """With a learning rate of 0 val/ade ties every epoch, so the best checkpoint stays epoch 0's;
    last.ckpt must still be the final step's (Lightning 2.6 alone left it at the best's, and a run
    resumed from it went back there)."""
    run = tmp_path / "run"
    result = train(train_cfg(run, shared_data_dir, "trainer.max_epochs=3", "trainer.limit_train_batches=2",
                             "trainer.limit_val_batches=1", "model.optimizer.lr=0.0", "logger=none"))
    assert result["global_step"] == 6
    assert torch.load(_last_ckpt(run), weights_only=False)["global_step"] == 6
    assert torch.load(result["best_checkpoint"], weights_only=False)["global_step"] == 2


def test_resume_continues_steps_and_schedule(tmp_path, shared_data_dir):
    common = ["trainer.limit_val_batches=2", "model.scheduler.step_size=2", "logger=none"]
    first = train_cfg(tmp_path / "a", shared_data_dir, "trainer.max_steps=4", *common)
    assert train(first)["global_step"] == 4
    ckpt = _last_ckpt(tmp_path / "a")
    resumed = train_cfg(tmp_path / "b", shared_data_dir, "trainer.max_steps=8", f"ckpt_path={ckpt}", *common)
    assert train(resumed)["global_step"] == 8
    state = torch.load(_last_ckpt(tmp_path / "b"), weights_only=False)
    assert state["global_step"] == 8
    sched = state["lr_schedulers"][0]
    assert sched["last_epoch"] == 8                                  # the schedule did not restart
    assert state["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(1e-4 * 0.9 ** 4)


def test_cosine_schedule_spans_the_run_and_warns_when_resumed_longer(tmp_path, shared_data_dir):
    """model/scheduler=cosine without T_max: the module fills the run's length, so the learning rate is
    eta_min (0) after the last step (T_max 2 would have it back at lr, 8 at lr/2); resumed to more steps,
    the checkpoint's schedule goes on and one line says so."""
    import warnings
    common = ["model/scheduler=cosine", "model.optimizer.lr=1e-3", "trainer.limit_val_batches=1", "logger=none"]
    train(train_cfg(tmp_path / "a", shared_data_dir, "trainer.max_steps=4", *common))
    state = torch.load(_last_ckpt(tmp_path / "a"), weights_only=False)
    assert state["lr_schedulers"][0]["T_max"] == 4 and state["lr_schedulers"][0]["last_epoch"] == 4
    assert state["optimizer_states"][0]["param_groups"][0]["lr"] == pytest.approx(0.0, abs=1e-12)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        train(train_cfg(tmp_path / "b", shared_data_dir, "trainer.max_steps=6",
                        f"ckpt_path={_last_ckpt(tmp_path / 'a')}", *common))
    said = [str(w.message) for w in caught if "model.scheduler" in str(w.message)]
    assert len(said) == 1 and "spans 4 steps" in said[0] and "this run 6" in said[0]


def test_with_run_length_fills_only_a_missing_length():
    from functools import partial

    from mtp.models.module import with_run_length
    cosine = partial(torch.optim.lr_scheduler.CosineAnnealingLR, eta_min=0.0)
    opt = torch.optim.SGD([torch.nn.Parameter(torch.zeros(1))], lr=1.0)
    assert with_run_length(cosine, 10)(opt).T_max == 10
    assert with_run_length(partial(cosine, T_max=3), 10)(opt).T_max == 3          # a length given is kept
    step = partial(torch.optim.lr_scheduler.StepLR, step_size=2)
    assert with_run_length(step, 10) is step                                       # not a whole-run schedule
    with pytest.raises(ValueError, match="CosineAnnealingLR spans the run, but the run has 0 optimizer steps"):
        with_run_length(cosine, 0)


def test_a_copied_run_folder_trained_on_keeps_one_last_ckpt(tmp_path, shared_data_dir):
    """``cp -r a b`` and train b on to more epochs: b resumes from its own last.ckpt, which stays its
    latest state (Lightning, seeing a's dirpath in the checkpoint, wrote last-v1.ckpt beside a stale
    last.ckpt, so the next resume of b went back to a's end), and a is left as it was."""
    import shutil

    common = ["trainer.limit_train_batches=2", "trainer.limit_val_batches=1", "logger=none"]
    train(train_cfg(tmp_path / "a", shared_data_dir, "trainer.max_epochs=1", *common))
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    result = train(train_cfg(tmp_path / "b", shared_data_dir, "trainer.max_epochs=2", *common))
    ckpts = tmp_path / "b" / "checkpoints"
    assert result["global_step"] == 4 and not list(ckpts.glob("last-v*.ckpt"))
    assert torch.load(_last_ckpt(tmp_path / "b"), weights_only=False)["global_step"] == 4
    assert result["last_checkpoint"] == str(ckpts / "last.ckpt") and Path(result["best_checkpoint"]).parent == ckpts
    assert len(list(ckpts.glob("epoch*.ckpt"))) == 1                   # top-1 across both epochs, in b
    assert torch.load(_last_ckpt(tmp_path / "a"), weights_only=False)["global_step"] == 2


def test_same_config_same_weights_and_metrics(tmp_path, shared_data_dir):
    outs = []
    for name in ("x", "y"):
        cfg = train_cfg(tmp_path / name, shared_data_dir, "trainer.max_steps=3", "trainer.limit_val_batches=2",
                        "logger=none", "seed=7")
        outs.append(train(cfg))
    a, b = (torch.load(_last_ckpt(tmp_path / n), weights_only=False)["state_dict"] for n in ("x", "y"))
    assert all(torch.equal(a[k], b[k]) for k in a)
    assert outs[0]["metrics"] == outs[1]["metrics"]
    saved = torch.load(_last_ckpt(tmp_path / "x"), weights_only=False)["mtp_config"]
    assert saved["seed"] == 7 and saved["raster"]["size"] == DEBUG_RASTER["size"]


@pytest.mark.slow
def test_ddp_two_processes_cpu(tmp_path):
    """Lightning's ddp: rank 1 is the script started again, into the same run folder."""
    r = cli("train.py", *DEBUG_CLI, "trainer=ddp", "trainer.devices=2", "trainer.max_steps=3",
            "trainer.limit_val_batches=2", f"paths.data_dir={tmp_path}/data", f"hydra.run.dir={tmp_path}/run")
    assert r.returncode == 0, r.stderr[-3000:]
    state = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", weights_only=False)
    assert state["global_step"] == 3
    assert json.loads((tmp_path / "run" / "train_metrics.json").read_text())["global_step"] == 3
    assert (tmp_path / "run" / "train_rank1.log").exists()          # rank 1 ran this job, logged beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data", "run"]   # and nowhere else


@pytest.mark.slow
def test_ddp_spawn_two_processes_cpu(tmp_path):
    r = cli("train.py", *DEBUG_CLI, "trainer=ddp_spawn", "trainer.devices=2", "trainer.max_steps=2",
            "trainer.limit_val_batches=1", f"paths.data_dir={tmp_path}/data", f"hydra.run.dir={tmp_path}/run")
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads((tmp_path / "run" / "train_metrics.json").read_text())["global_step"] == 2


@pytest.mark.slow
def test_multirun_with_ddp(tmp_path):
    """Each job of a sweep starts its own ranks with its own values, in its own folder."""
    r = cli("train.py", "-m", *DEBUG_CLI, "modes=1,2", "trainer=ddp", "trainer.devices=2", "trainer.max_steps=2",
            "trainer.limit_val_batches=1", f"paths.data_dir={tmp_path}/data", f"hydra.sweep.dir={tmp_path}/sweep")
    assert r.returncode == 0, r.stderr[-3000:]
    for job in ("0", "1"):
        run = tmp_path / "sweep" / job
        assert (run / "checkpoints" / "last.ckpt").exists() and (run / "train_rank1.log").exists()
        saved = torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)["mtp_config"]
        assert saved["modes"] == int(job) + 1
    assert sorted(p.name for p in (tmp_path / "sweep").iterdir() if p.is_dir()) == ["0", "1"]


def test_finished_run_is_skipped_and_interrupted_run_resumes(tmp_path, shared_data_dir):
    common = ["trainer.limit_val_batches=1", "logger=none", "test_after_fit=true"]
    run = tmp_path / "sweep" / "job"
    first = train(train_cfg(run, shared_data_dir, "trainer.max_steps=3", *common))
    assert first["complete"] and first["global_step"] == 3 and "ade" in first["test"]
    stamp = (run / "metrics.json").stat().st_mtime_ns
    again = train(train_cfg(run, shared_data_dir, "trainer.max_steps=3", *common))   # re-launched sweep
    assert again["global_step"] == 3 and (run / "metrics.json").stat().st_mtime_ns == stamp
    # Another config in the same directory is not "finished": with last.ckpt there it resumes.
    longer = train(train_cfg(run, shared_data_dir, "trainer.max_steps=5", *common))
    assert longer["global_step"] == 5 and (run / "metrics.json").stat().st_mtime_ns != stamp


@pytest.mark.slow
def test_table1_sweep_runs_rows_and_a_relaunch_skips_them(tmp_path):
    args = ["-cd", "sweeps", "-cn", "table1_cpu", *DEBUG_CLI, "method=ukf,stp", "trainer.max_steps=2",
            "trainer.max_epochs=1", "trainer.limit_val_batches=1", "data.loader.num_workers=0",
            f"paths.output_dir={tmp_path}", f"paths.data_dir={tmp_path}/data"]
    r = cli("train.py", *args)
    assert r.returncode == 0, r.stderr[-3000:]
    runs = {p.parent.name: p for p in (tmp_path / "sweeps" / "table1_cpu").glob("*/metrics.json")}
    assert set(runs) == {"ukf", "stp"}
    labels = {json.loads(p.read_text())["model"]["label"] for p in runs.values()}
    assert labels == {"UKF", "STP"}
    stamps = {k: p.stat().st_mtime_ns for k, p in runs.items()}
    r = cli("train.py", *args)
    assert r.returncode == 0 and (r.stdout + r.stderr).count("already holds this finished run") == 2
    assert all(p.stat().st_mtime_ns == stamps[k] for k, p in runs.items())


@pytest.mark.slow
def test_parallel_sweep_rows_share_one_precompute(tmp_path):
    r = cli("train.py", "-cd", "sweeps", "-cn", "table1_cpu", *DEBUG_CLI, "method=ukf,stp", "trainer.max_steps=2",
            "trainer.max_epochs=1", "trainer.limit_val_batches=1", "data.loader.num_workers=0",
            "hydra/launcher=joblib", "hydra.launcher.n_jobs=2", "threads=1", f"paths.output_dir={tmp_path}",
            f"paths.data_dir={tmp_path}/data")
    assert r.returncode == 0, r.stderr[-3000:]
    logs = [p.read_text() for p in (tmp_path / "sweeps" / "table1_cpu").glob("*/train.log")]
    assert len(logs) == 2 and sum(log.count("precomputing synthetic") for log in logs) == 1
    evaluations = list((tmp_path / "sweeps" / "table1_cpu").glob("*/metrics.json"))
    assert len(evaluations) == 2
    # each job ran on one thread (threads=1: two jobs at once on two cores), the learned row's training too
    assert [json.loads(p.read_text())["hardware"]["threads"] for p in evaluations] == [1, 1]
    fitted = json.loads((tmp_path / "sweeps" / "table1_cpu" / "stp" / "train_metrics.json").read_text())
    assert fitted["hardware"]["threads"] == 1


def test_checkpoints_from_before_a_new_setting_still_resume():
    from mtp.run.checkpoints import config_differences

    old = {"model": {"hidden": [8]}, "modes": 3}
    assert config_differences(old, {"model": {"hidden": [8], "kinematic_prior": "none"}, "modes": 3}) == []
    assert config_differences(old, {"model": {"hidden": [8], "kinematic_prior": "cv"}, "modes": 3}) == [
        "model.kinematic_prior: 'none' -> 'cv'"]
