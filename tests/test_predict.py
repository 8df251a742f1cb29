"""Prediction with a checkpoint for scenes with or without a future: the Python API against the
evaluation path, predict.py on the real AV2 files (the AV2 submission), bad requests."""
import numpy as np
import pyarrow.parquet as pq
import pytest
import torch

from conftest import DEBUG, cli, compose, user_error
from mtp.data.sources.av2 import AV2Source
from mtp.run.predict import Predictor, to_world


def test_predictions_match_the_evaluation_path(tiny_ckpt, shared_data_dir, tmp_path):
    """An actor predicted from its scene (raster rendered on the fly, world frame) gives what the
    model gives on the precomputed test sample of that actor (actor frame)."""
    from mtp.run.builders import build_datamodule, build_source, ensure_dataset

    cfg = compose("precompute", DEBUG + [f"paths.data_dir={shared_data_dir}", "workers=1"])
    dm = build_datamodule(cfg, ensure_dataset(cfg, progress=False))
    dm.setup()
    sample = dm.datasets["test"][5]
    scene = build_source(cfg.data).load(sample["scene_id"])
    predictor = Predictor.from_checkpoint(tiny_ckpt, device="cpu", precision="32")
    out = predictor.predict(scene, actors=[sample["track_id"]], t=int(sample["t"]))
    assert out["track_id"] == [sample["track_id"]] and out["traj"].shape == (1, 2, 60, 2)
    assert np.allclose(out["probs"].sum(1), 1.0)
    with torch.no_grad():
        ref = predictor.model.float()(sample["raster"][None], sample["state"][None])
    expected = to_world(ref["traj"].double().numpy(), sample["actor_pose"][None].numpy())
    assert np.abs(out["traj"] - expected).max() < 1e-4
    assert np.allclose(out["probs"], ref["logits"].softmax(-1).double().numpy(), atol=1e-6)


def test_requests_by_name_that_cannot_be_predicted_are_one_line_errors(tiny_ckpt, av2_dir):
    scene = AV2Source(av2_dir).load(AV2Source(av2_dir).scene_ids()[0])
    predictor = Predictor.from_checkpoint(tiny_ckpt, device="cpu")
    with pytest.raises(ValueError, match=f"actors: scene {scene.id} has no track nope"):
        predictor.predict(scene, actors=["nope"])
    focal = scene.tracks.ids[scene.focal_track]
    with pytest.raises(ValueError, match=rf"track {focal} at step 0 has 0 valid steps of the 0 before it"):
        predictor.predict(scene, actors=[focal], t=0)
    with pytest.raises(ValueError, match="t=500"):
        predictor.predict(scene, t=500)


def test_predict_cli_on_av2_writes_world_frame_predictions_and_the_submission(tmp_path, av2_dir, tiny_ckpt):
    out = tmp_path / "pred"
    common = [f"ckpt_path={tiny_ckpt}", "data=av2", f"data.root={av2_dir}", "split=all", f"out={out}",
              f"paths.output_dir={tmp_path}", "evaluation.num_workers=2", "evaluation.progress=false"]
    r = cli("predict.py", *common, "format=av2")
    assert r.returncode == 0, r.stderr[-2000:]
    src = AV2Source(av2_dir)
    scenes = {sid: src.load(sid) for sid in src.scene_ids()}
    assert any(s.meta["has_future"] is False for s in scenes.values())     # a test-split scenario is among them
    pred = pq.read_table(out / "predictions.parquet").to_pydict()
    assert len(pred["scene_id"]) == 4 * 2 and set(pred["scene_id"]) == set(scenes)   # 4 focal tracks x 2 modes
    for i in range(0, len(pred["scene_id"]), 2):
        scene = scenes[pred["scene_id"][i]]
        focal = scene.focal_track
        assert pred["track_id"][i] == scene.tracks.ids[focal] and pred["t"][i] == 49
        assert pred["probability"][i] + pred["probability"][i + 1] == pytest.approx(1.0)
        first = np.array([pred["x"][i][0], pred["y"][i][0]])       # 0.1 s ahead, in the world frame
        assert np.linalg.norm(first - scene.tracks.position[focal, 49]) < 3.0
    sub = pq.read_table(out / "submission_av2.parquet").to_pydict()
    assert list(sub) == ["scenario_id", "track_id", "probability", "predicted_trajectory_x", "predicted_trajectory_y"]
    assert len(sub["scenario_id"]) == 8 and all(len(x) == 60 for x in sub["predicted_trajectory_x"])
    for sid in scenes:
        p = [pr for s, pr in zip(sub["scenario_id"], sub["probability"]) if s == sid]
        assert len(p) == 2 and sum(p) == pytest.approx(1.0)
    # the folder now holds predictions: refused without overwrite, one line
    r = cli("predict.py", *common)
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1].startswith(
        f"error: out: {out}/predictions.parquet, {out}/predict.json exist; choose another out or pass overwrite=true")
    # overwrite=true and an unknown actor in-process (the refusal above is the command line's one-line check)
    from mtp.run.predict import predict

    inproc = [o for o in common if not o.startswith(("paths.output_dir=", "evaluation.num_workers="))] + [
        f"paths.run_dir={tmp_path / 'p'}", "evaluation.num_workers=0", "overwrite=true"]
    before = (out / "predictions.parquet").stat().st_mtime_ns
    predict(compose("predict", inproc))
    assert (out / "predictions.parquet").stat().st_mtime_ns > before
    again = pq.read_table(out / "predictions.parquet").to_pydict()   # every actor now, not format=av2's focal ones
    assert set(again["scene_id"]) == set(scenes) and len(again["scene_id"]) > len(pred["scene_id"])
    with user_error("has no track nope"):
        predict(compose("predict", inproc + ["actors=[nope]"]))
    # any file it would write is refused without overwrite, each named, not only predictions.parquet
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "predict.json").write_text("my own json")
    (mine / "submission_av2.parquet").write_text("my own submission")
    fresh = [o for o in inproc if o != "overwrite=true" and not o.startswith("out=")] + [f"out={mine}", "format=av2"]
    with user_error(rf"out: {mine}/predict.json, {mine}/submission_av2.parquet exist; choose another out"):
        predict(compose("predict", fresh))
    assert (mine / "predict.json").read_text() == "my own json" and not (mine / "predictions.parquet").exists()
    assert (mine / "submission_av2.parquet").read_text() == "my own submission"


def test_predict_cli_on_the_synthetic_world(tmp_path, tiny_ckpt):
    """Any source: every stride-th step of every test scene, no precompute."""
    from mtp.data.precompute import assign_splits
    from mtp.run.builders import build_source

    out = tmp_path / "pred"
    r = cli("predict.py", f"ckpt_path={tiny_ckpt}", "split=test", f"out={out}", f"paths.output_dir={tmp_path}",
            f"paths.data_dir={tmp_path}/data", "evaluation.num_workers=0", "evaluation.progress=false")
    assert r.returncode == 0, r.stderr[-2000:]
    assert not (tmp_path / "data").exists()                              # nothing precomputed
    pred = pq.read_table(out / "predictions.parquet").to_pydict()
    cfg = compose("precompute", DEBUG)
    source = build_source(cfg.data)
    splits = assign_splits(source.scene_ids(), (3, 1, 1), 4)
    assert set(pred["scene_id"]) == {s for s, sp in splits.items() if sp == "test"}
    assert len(pred["t"]) % 2 == 0 and set(np.array(pred["t"]) % 5) == {0}
    assert set(pred["mode"]) == {0, 1}
