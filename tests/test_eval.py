"""eval.py: checkpoints and baselines through one path, on the tiny world and on real AV2 files."""
import json

import pytest
import torch

from conftest import TINY_RASTER, cli, eval_cfg, tiny_overrides, train_cfg
from mtp.training import train


def tiny_data(data_dir):
    """The tiny world's data + raster overrides (for baselines, which take data=synthetic)."""
    return [o for o in tiny_overrides(data_dir.parent, workers=False) if not o.startswith("paths.")]


def test_checkpoint_eval_writes_metrics_tables_and_plot(tmp_path, shared_data_dir, tiny_ckpt):
    from mtp.evaluation import evaluate

    out = evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    m = json.loads((tmp_path / "e" / "metrics.json").read_text())
    assert m["metrics"]["ade"] == out["metrics"]["ade"] > 0
    assert m["samples"] == m["dataset"]["split_samples"] == m["slices"]["all"]["samples"] > 0
    assert m["config"]["modes"] == 2 and m["model"]["label"] == "MTP-disp M=2"
    assert m["checkpoint"] == str(tiny_ckpt.resolve())
    sel = m["errors"]["selected"]["all"]
    assert set(sel) == {"displacement", "along", "cross"} and {"at_1s", "at_6s", "average"} <= set(sel["along"])
    assert set(m["leaderboard"]["all"]) >= {"min_ade_1", "min_ade_2", "miss_rate_2", "brier_min_fde_2"}
    cal = m["calibration"]
    assert sum(cal["modes"]["count"]) == 2 * m["samples"]
    assert cal["maneuvers"]["maneuvers"]["left"]["samples_with_truth"] == m["samples"]  # synthetic: truth known
    tables = (tmp_path / "e" / "tables.md").read_text()
    assert "| MTP-disp M=2 |" in tables and "Cross-track @6s" in tables and "Straight (" in tables
    assert (tmp_path / "e" / "calibration.png").read_bytes()[:4] == b"\x89PNG"


def test_checkpoint_eval_refuses_shards_of_another_raster(tmp_path, shared_data_dir, tiny_ckpt):
    from mtp.evaluation import CheckpointMismatch, evaluate

    other = train_cfg(tmp_path / "o", shared_data_dir, "trainer.fast_dev_run=true", "raster.size=32",
                      "raster.resolution=1.875", "data.store.dir=" + str(tmp_path / "shards32"))
    train(other)
    cfg = eval_cfg(tmp_path / "e2", shared_data_dir, f"ckpt_path={tiny_ckpt}", f"shard_dir={tmp_path / 'shards32'}")
    with pytest.raises(CheckpointMismatch, match="raster config"):
        evaluate(cfg)


def test_same_checkpoint_same_metrics(tmp_path, shared_data_dir, tiny_ckpt):
    from mtp.evaluation import evaluate

    a = evaluate(eval_cfg(tmp_path / "a", shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    b = evaluate(eval_cfg(tmp_path / "b", shared_data_dir, f"ckpt_path={tiny_ckpt}", "batch_size=7"))
    assert a["metrics"] == pytest.approx(b["metrics"], rel=1e-5)


@pytest.mark.parametrize("baseline,label", [("ukf", "UKF"), ("cv", "CV")])
def test_baselines_run_through_the_same_path(tmp_path, shared_data_dir, baseline, label):
    from mtp.evaluation import evaluate

    out = evaluate(eval_cfg(tmp_path / "b", shared_data_dir, f"model={baseline}", *tiny_data(shared_data_dir)))
    assert out["model"]["label"] == label and out["checkpoint"] is None
    assert out["metrics"]["fallback_rate"] == 0.0 and out["metrics"]["ade"] > 0
    assert out["calibration"]["modes"]["ece"] == pytest.approx(0.0)      # one mode, p = 1, always the best match
    assert (tmp_path / "b" / "tables.md").exists() and (tmp_path / "b" / "calibration.png").exists()


def test_ukf_uses_the_turn_rate(tmp_path, shared_data_dir):
    """On turns the CTRA model must beat constant velocity (it knows the heading-change rate)."""
    from mtp.evaluation import evaluate

    res = {b: evaluate(eval_cfg(tmp_path / b, shared_data_dir, f"model={b}", *tiny_data(shared_data_dir)))
           for b in ("ukf", "cv")}
    turns = lambda r: r["errors"]["selected"]["left"]["displacement"]["at_1s"]  # noqa: E731
    assert turns(res["ukf"]) < turns(res["cv"])


def test_eval_cli_errors(tmp_path, tiny_ckpt):
    r = cli("eval.py", f"paths.output_dir={tmp_path}")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith("error: ckpt_path=")
    r = cli("eval.py", f"paths.output_dir={tmp_path}", "model=ukf", f"ckpt_path={tiny_ckpt}")
    assert r.returncode == 2 and "not both" in r.stderr.strip().splitlines()[-1]


def test_train_with_a_baseline_evaluates_it(tmp_path, shared_data_dir):
    """A sweep row model=ukf: nothing to fit, evaluated on the run's test split."""
    result = train(train_cfg(tmp_path / "u", shared_data_dir, "model=ukf", "logger=none"))
    assert result["complete"] and result["global_step"] == 0 and result["test"]["ade"] > 0
    m = json.loads((tmp_path / "u" / "metrics.json").read_text())
    assert m["model"]["label"] == "UKF" and m["samples"] == m["dataset"]["split_samples"]
    assert not (tmp_path / "u" / "checkpoints").exists()


@pytest.mark.slow
def test_av2_checkpoint_and_baseline_cli(tmp_path, av2_dir, tiny_ckpt):
    """The real AV2 files: a synthetic-trained checkpoint and the UKF baseline, by command line."""
    common = [f"paths.output_dir={tmp_path}", f"paths.data_dir={tmp_path}/data", "data=av2", f"data.root={av2_dir}",
              "split=train", "num_workers=0", "workers=1", "progress=false"]
    r = cli("eval.py", f"ckpt_path={tiny_ckpt}", f"hydra.run.dir={tmp_path}/ckpt", *common)
    assert r.returncode == 0, r.stderr[-2000:]
    m = json.loads((tmp_path / "ckpt" / "metrics.json").read_text())
    assert m["dataset"]["name"] == "av2" and m["samples"] > 0 and m["config"]["raster"]["size"] == TINY_RASTER["size"]
    assert "samples_with_truth" not in m["calibration"]["maneuvers"]["maneuvers"]["left"]   # no truth in real data
    assert "| MTP-disp M=2 |" in r.stdout
    r = cli("eval.py", "model=ukf", f"hydra.run.dir={tmp_path}/ukf", f"raster.size={TINY_RASTER['size']}",
            f"raster.resolution={TINY_RASTER['resolution']}", *common)
    assert r.returncode == 0, r.stderr[-2000:]
    u = json.loads((tmp_path / "ukf" / "metrics.json").read_text())
    assert u["samples"] == m["samples"] and u["model"]["label"] == "UKF"
    assert torch.isfinite(torch.tensor(u["metrics"]["ade"]))
