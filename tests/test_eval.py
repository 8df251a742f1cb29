"""eval.py: checkpoints and baselines through one path, on the tiny world and on real AV2 files."""
import json

import pytest
import torch
from conftest import DEBUG, DEBUG_RASTER, cli, eval_cfg, train_cfg, user_error

from mtp.run.evaluate import evaluate
from mtp.run.train import train


def test_checkpoint_eval_writes_metrics_tables_and_plot(tmp_path, shared_data_dir, tiny_ckpt):
    out = evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    traj = m["results"]["trajectory"]
    assert m["metrics"]["ade"] == out["metrics"]["ade"] > 0
    assert m["samples"] == m["dataset"]["split_samples"] == traj["slices"]["all"]["samples"] > 0
    assert m["config"]["modes"] == 2 and m["model"]["label"] == "MTP-disp M=2"
    assert m["checkpoint"] == str(tiny_ckpt.resolve())
    sel = traj["errors"]["selected"]["all"]
    assert set(sel) == {"displacement", "along", "cross"} and {"at_1s", "at_6s", "average"} <= set(sel["along"])
    assert set(traj["leaderboard"]["all"]) >= {"min_ade_1", "min_ade_2", "miss_rate_2", "brier_min_fde_2"}
    assert sum(m["results"]["mode_calibration"]["count"]) == 2 * m["samples"]
    assert m["metrics"]["mode_ece"] == m["results"]["mode_calibration"]["ece"]
    man = m["results"]["maneuver_calibration"]["maneuvers"]
    assert man["left"]["samples_with_truth"] == m["samples"]  # synthetic: truth known
    tables = (tmp_path / "e" / "tables.md").read_text()
    assert "| MTP-disp M=2 |" in tables and "Cross-track @6s" in tables and "Straight (" in tables
    assert (tmp_path / "e" / "calibration.png").read_bytes()[:4] == b"\x89PNG"


def test_checkpoint_eval_refuses_shards_of_another_raster(tmp_path, shared_data_dir, tiny_ckpt):
    from mtp.run.checkpoints import CheckpointMismatch

    other = train_cfg(tmp_path / "o", shared_data_dir, "trainer.fast_dev_run=true", "raster.size=32",
                      "raster.resolution=1.875", "data.store.dir=" + str(tmp_path / "shards32"))
    train(other)
    cfg = eval_cfg(tmp_path / "e2", shared_data_dir, f"ckpt_path={tiny_ckpt}", f"shard_dir={tmp_path / 'shards32'}")
    with pytest.raises(CheckpointMismatch, match="raster config"):
        evaluate(cfg)


def test_same_checkpoint_same_metrics(tmp_path, shared_data_dir, tiny_ckpt):
    a = evaluate(eval_cfg(tmp_path / "a", shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    b = evaluate(eval_cfg(tmp_path / "b", shared_data_dir, f"ckpt_path={tiny_ckpt}", "evaluation.batch_size=7"))
    assert a["metrics"] == pytest.approx(b["metrics"], rel=1e-5)


def test_ablation_scores_the_same_model_on_rasters_without_the_layers(tmp_path, shared_data_dir, tiny_ckpt):
    full = evaluate(eval_cfg(tmp_path / "full", shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    evaluate(eval_cfg(tmp_path / "cut", shared_data_dir, f"ckpt_path={tiny_ckpt}", "ablate=[lanes,drivable]"))
    m = json.loads((tmp_path / "cut" / "metrics.json").read_text())
    assert m["model"]["dropped_layers"] == ["drivable", "lanes"]
    assert m["config"]["raster"]["drop_layers"] == ["drivable", "lanes"]
    assert json.loads((tmp_path / "full" / "metrics.json").read_text())["model"]["dropped_layers"] == []
    assert m["samples"] == full["samples"] and m["metrics"]["ade"] != pytest.approx(full["metrics"]["ade"], rel=1e-6)
    with pytest.raises(ValueError, match=r"raster.drop_layers: unknown layer\(s\) map"):
        evaluate(eval_cfg(tmp_path / "bad", shared_data_dir, f"ckpt_path={tiny_ckpt}", "ablate=[map]"))


def test_state_ablation_scores_the_model_with_those_state_fields_at_zero(tmp_path, shared_data_dir, tiny_ckpt):
    """ablate=[state.acceleration,state.heading_rate]: the same rasters and weights, the state's acceleration and
    heading rate 0 (the model's own forward on the zeroed state, by hand); speed is not offered, nor unknown fields."""
    from mtp.evaluation.ablation import StateAblation, split_ablation
    from mtp.run.builders import model_from_checkpoint
    from mtp.run.checkpoints import load_checkpoint

    cut = evaluate(eval_cfg(tmp_path / "cut", shared_data_dir, f"ckpt_path={tiny_ckpt}", "evaluation.precision=32",
                            "ablate=[state.heading_rate,state.acceleration]"))
    m = json.loads((tmp_path / "cut" / "metrics.json").read_text())
    assert m["model"]["ablated_state"] == ["acceleration", "heading_rate"] and m["model"]["dropped_layers"] == []
    assert cut["samples"] > 0
    ckpt, saved = load_checkpoint(tiny_ckpt)
    model = model_from_checkpoint(ckpt, saved, str(tiny_ckpt)).eval()
    channels, size = next(model.backbone.parameters()).shape[1], int(saved.raster.size)   # the stem's input
    raster = torch.randint(0, 256, (4, channels, size, size), dtype=torch.uint8,
                           generator=torch.Generator().manual_seed(0))
    state = torch.tensor([[5.0, 1.5, 0.3], [2.0, -2.0, -0.1], [9.0, 0.5, 0.0], [0.5, 0.0, 0.2]])
    with torch.no_grad():
        got = StateAblation(model, ["acceleration", "heading_rate"])(raster, state)
        want = model(raster, state * torch.tensor([1.0, 0.0, 0.0]))
        plain = model(raster, state)
    assert torch.equal(got["traj"], want["traj"]) and not torch.equal(got["traj"], plain["traj"])
    assert split_ablation(["lanes", "state.acceleration", "lanes"]) == (["lanes"], ["acceleration"])
    for bad in ("state.speed", "state.jerk"):
        with pytest.raises(ValueError, match=rf"ablate: unknown state field '{bad}' \(one of state.acceleration, "):
            evaluate(eval_cfg(tmp_path / "bad", shared_data_dir, f"ckpt_path={tiny_ckpt}", f"ablate=[{bad}]"))


def test_mode_temperature_rescales_the_scored_probabilities(tmp_path, shared_data_dir, tiny_ckpt):
    """eval.py mode_temperature=2: the same trajectories, probabilities softmax(logits / 2); the calibration's
    grid (2^(1/8) apart) then scores at T what the plain run scored at 2T, eight grid steps on."""
    one = evaluate(eval_cfg(tmp_path / "one", shared_data_dir, f"ckpt_path={tiny_ckpt}", "evaluation.precision=32"))
    two = evaluate(eval_cfg(tmp_path / "two", shared_data_dir, f"ckpt_path={tiny_ckpt}", "evaluation.precision=32",
                            "mode_temperature=2"))
    assert json.loads((tmp_path / "two" / "metrics.json").read_text())["model"]["mode_temperature"] == 2.0
    assert two["metrics"]["min_ade_2"] == pytest.approx(one["metrics"]["min_ade_2"], rel=1e-6)
    a, b = one["results"]["mode_calibration"]["temperature"], two["results"]["mode_calibration"]["temperature"]
    assert b["grid"][:-8] == pytest.approx(a["grid"][:-8]) and a["grid"][8] == pytest.approx(2 * a["grid"][0])
    assert b["nll"][:-8] == pytest.approx(a["nll"][8:], rel=1e-5)
    assert one["metrics"]["mode_temperature"] == a["fitted"]
    with pytest.raises(ValueError, match="mode_temperature must be a number > 0"):
        evaluate(eval_cfg(tmp_path / "bad", shared_data_dir, f"ckpt_path={tiny_ckpt}", "mode_temperature=-1"))


@pytest.mark.parametrize("baseline,label", [("ukf", "UKF"), ("cv", "CV")])
def test_baselines_run_through_the_same_path(tmp_path, shared_data_dir, baseline, label):
    out = evaluate(eval_cfg(tmp_path / "b", shared_data_dir, f"baseline={baseline}", *DEBUG))
    assert out["model"]["label"] == label and out["checkpoint"] is None
    assert out["metrics"]["fallback_rate"] == 0.0 and out["metrics"]["ade"] > 0
    assert out["results"]["mode_calibration"]["ece"] == pytest.approx(0.0)      # one mode, p = 1, always the best match
    assert (tmp_path / "b" / "tables.md").exists() and (tmp_path / "b" / "calibration.png").exists()


def test_ukf_uses_the_turn_rate(tmp_path, shared_data_dir):
    """On turns the CTRA model must beat constant velocity (it knows the heading-change rate); on the
    train split of the debug world, its largest (26 left and 31 right turns)."""
    res = {b: evaluate(eval_cfg(tmp_path / b, shared_data_dir, f"baseline={b}", "split=train", *DEBUG))
           for b in ("ukf", "cv")}
    at_1s = lambda r, m: r["results"]["trajectory"]["errors"]["selected"][m]["displacement"]["at_1s"]  # noqa: E731
    for turn in ("left", "right"):
        assert res["ukf"]["results"]["trajectory"]["slices"][turn]["samples"] >= 20
        assert at_1s(res["ukf"], turn) < at_1s(res["cv"], turn)


def test_eval_cli_errors(tmp_path, tiny_ckpt):
    r = cli("eval.py", f"paths.output_dir={tmp_path}")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith("error: ckpt_path=")
    with user_error("not both"):   # both given: in-process, a user error like the one above
        evaluate(eval_cfg(tmp_path / "both", tmp_path / "data", "baseline=ukf", f"ckpt_path={tiny_ckpt}"))


def test_train_with_a_baseline_evaluates_it(tmp_path, shared_data_dir):
    """A sweep row method=ukf: nothing to fit, evaluated on the run's test split."""
    result = train(train_cfg(tmp_path / "u", shared_data_dir, "method=ukf", "logger=none"))
    assert result["complete"] and result["global_step"] == 0 and result["test"]["ade"] > 0
    m = json.loads((tmp_path / "u" / "metrics.json").read_text())
    assert m["model"]["label"] == "UKF" and m["samples"] == m["dataset"]["split_samples"]
    assert not (tmp_path / "u" / "checkpoints").exists()


@pytest.mark.slow
def test_av2_checkpoint_and_baseline_cli(tmp_path, av2_dir, tiny_ckpt):
    """The real AV2 files: a synthetic-trained checkpoint and the UKF baseline, by command line."""
    common = [f"paths.output_dir={tmp_path}", f"paths.data_dir={tmp_path}/data", "data=av2", f"data.root={av2_dir}",
              "split=train", "data.split.ratios=[1,0,0]", "evaluation.num_workers=0", "workers=1",
              "evaluation.progress=false"]   # the 4 sample scenarios all in train
    r = cli("eval.py", f"ckpt_path={tiny_ckpt}", f"hydra.run.dir={tmp_path}/ckpt", *common)
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads((tmp_path / "ckpt" / "metrics.json").read_text())
    assert m["dataset"]["name"] == "av2" and m["samples"] > 0 and m["config"]["raster"]["size"] == DEBUG_RASTER["size"]
    # no truth in real data
    assert "samples_with_truth" not in m["results"]["maneuver_calibration"]["maneuvers"]["left"]
    assert "| MTP-disp M=2 |" in r.stdout
    r = cli("eval.py", "baseline=ukf", f"hydra.run.dir={tmp_path}/ukf", "raster=debug", "threads=1", *common)
    assert r.returncode == 0, r.stderr[-2000:]
    u = json.loads((tmp_path / "ukf" / "metrics.json").read_text())
    assert u["samples"] == m["samples"] and u["model"]["label"] == "UKF"
    assert u["hardware"]["threads"] == 1                 # threads=1: the evaluation's process on one thread
    assert torch.isfinite(torch.tensor(u["metrics"]["ade"]))
