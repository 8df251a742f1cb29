"""Export: TorchScript and ONNX files give the eager model's trajectories and probabilities (softmax
once) on real rasters, at any batch size."""
import json

import numpy as np
import pytest
import torch

from conftest import DEBUG, cli, compose


@pytest.fixture(scope="module")
def real_batch(shared_data_dir, av2_dir):
    """Rasters and states of the pipeline: 6 debug-world test samples and the 4 AV2 focal tracks."""
    from mtp.data.requests import collate_requests, render_requests, request_fields, requests
    from mtp.data.samples import SampleConfig
    from mtp.data.sources.av2 import AV2Source
    from mtp.run.builders import build_datamodule, ensure_dataset
    from mtp.run.configs import dataset_spec

    cfg = compose("precompute", DEBUG + [f"paths.data_dir={shared_data_dir}", "workers=1"])
    dm = build_datamodule(cfg, ensure_dataset(cfg, progress=False))
    dm.setup()
    synth = dm.datasets["test"].__getitems__(list(range(6)))
    raster_cfg, samples = dataset_spec(cfg).raster, SampleConfig(actors="focal", actor_types=("vehicle", "cyclist"))
    av2 = AV2Source(av2_dir)
    rendered = []
    for sid in av2.scene_ids():
        scene = av2.load(sid)
        rows, steps = requests(scene, samples)
        rendered += list(render_requests(scene, request_fields(scene, rows, steps, samples), raster_cfg))
    real = collate_requests(rendered)
    return torch.cat([synth["raster"], real["raster"]]), torch.cat([synth["state"], real["state"]])


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
def test_exported_model_matches_eager_on_real_rasters(tmp_path, tiny_ckpt, real_batch, fmt):
    from mtp.run.builders import load_model
    from mtp.run.export import run_exported

    out = tmp_path / f"model.{fmt}"
    r = cli("export.py", f"ckpt_path={tiny_ckpt}", f"format={fmt}", f"out={out}", f"paths.output_dir={tmp_path}")
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads((tmp_path / f"model.{fmt}.json").read_text())
    assert info["check"]["max_abs_error_vs_eager"] < 1e-4 and info["inputs"]["raster"]["shape"][1:] == [3, 64, 64]
    model, _ = load_model(tiny_ckpt)
    raster, state = real_batch
    with torch.no_grad():
        ref = model.float()(raster, state)
    for n in (1, len(raster)):                      # a dynamic batch dimension
        traj, probs = run_exported(out, fmt, raster[:n], state[:n])
        assert traj.shape == (n, 2, 60, 2) and probs.shape == (n, 2)
        assert np.abs(traj - ref["traj"][:n].numpy()).max() < 1e-4
        assert np.abs(probs - ref["logits"][:n].softmax(-1).numpy()).max() < 1e-5      # softmax once, here
        assert np.allclose(probs.sum(1), 1.0, atol=1e-6)


def test_export_refuses_to_overwrite(tmp_path, tiny_ckpt):
    out = tmp_path / "model.pt"
    out.write_text("someone's file")
    r = cli("export.py", f"ckpt_path={tiny_ckpt}", "format=torchscript", f"out={out}", f"paths.output_dir={tmp_path}")
    assert r.returncode == 2 and r.stderr.strip().splitlines()[-1] == f"error: out: {out} exists; choose another " \
                                                                       f"out or pass overwrite=true to replace it"
    assert out.read_text() == "someone's file"
    # the side file it would write beside the model is anyone's too (in-process: the CLI mapping is checked above)
    from conftest import compose, user_error
    from mtp.run.export import export

    side = tmp_path / "other.pt.json"
    side.write_text("my notes")
    with user_error(rf"out: {side} exists; choose another out or pass overwrite=true to replace it"):
        export(compose("export", [f"ckpt_path={tiny_ckpt}", "format=torchscript", f"out={tmp_path / 'other.pt'}",
                                  f"paths.run_dir={tmp_path / 'e'}"]))
    assert side.read_text() == "my notes" and not (tmp_path / "other.pt").exists()


def test_a_model_that_sees_the_history_trains_evaluates_and_exports_with_it(tmp_path, shared_data_dir):
    """``model.inputs=[state,history]``: the training step, the evaluation loop and the exported file
    all feed the samples' history; the exported model takes it after the state and matches eager."""
    from conftest import eval_cfg, train_cfg

    from mtp.run.builders import load_model
    from mtp.run.evaluate import evaluate
    from mtp.run.export import example_inputs, run_exported
    from mtp.run.train import train

    run = tmp_path / "run"
    train(train_cfg(run, shared_data_dir, "trainer.max_steps=2", "trainer.limit_val_batches=1", "logger=none",
                    "model.inputs=[state,history]", "model.kinematic_prior=cv"))
    ckpt = run / "checkpoints" / "last.ckpt"
    model, saved = load_model(ckpt)
    assert model.extra_inputs == ("history", "history_valid") and model.head.mlp[0].in_features == 3 + 3 * 10
    metrics = evaluate(eval_cfg(tmp_path / "eval", shared_data_dir, f"ckpt_path={ckpt}"))
    assert metrics["samples"] > 0 and np.isfinite(metrics["metrics"]["ade"])
    # predicting from a scene renders the request's history too: the same as on its precomputed sample
    from conftest import DEBUG, compose as compose_cfg

    from mtp.run.builders import build_datamodule, build_source, ensure_dataset
    from mtp.run.predict import Predictor, to_world

    pcfg = compose_cfg("precompute", DEBUG + [f"paths.data_dir={shared_data_dir}", "workers=1"])
    dm = build_datamodule(pcfg, ensure_dataset(pcfg, progress=False))
    dm.setup()
    sample = dm.datasets["test"][5]
    predictor = Predictor.from_checkpoint(ckpt, device="cpu", precision="32")
    got = predictor.predict(build_source(pcfg.data).load(sample["scene_id"]), actors=[sample["track_id"]],
                            t=int(sample["t"]))
    with torch.no_grad():
        ref = predictor.model.float()(*(sample[k][None] for k in ("raster", "state", "history", "history_valid")))
    assert np.abs(got["traj"] - to_world(ref["traj"].double().numpy(), sample["actor_pose"][None].numpy())).max() < 1e-4
    out = tmp_path / "model.pt"
    r = cli("export.py", f"ckpt_path={ckpt}", "format=torchscript", f"out={out}", f"paths.output_dir={tmp_path}")
    assert r.returncode == 0, r.stderr[-2000:]
    info = json.loads((tmp_path / "model.pt.json").read_text())
    assert info["inputs"]["history"]["shape"] == ["batch", 10, 2] and "history_valid" in info["inputs"]
    from mtp.run.configs import dataset_spec

    inputs = example_inputs(dataset_spec(saved).raster, 4, seed=3, history_steps=10)
    traj, probs = run_exported(out, "torchscript", *inputs)
    with torch.no_grad():
        ref = model.float()(*inputs)
    assert np.abs(traj - ref["traj"].numpy()).max() < 1e-4
    moved = list(inputs)
    moved[2] = moved[2] + 0.5                                          # another history, another prediction
    assert np.abs(run_exported(out, "torchscript", *moved)[0] - traj).max() > 1e-3


def test_mode_temperature_divides_the_logits_out_of_training_and_in_the_export():
    from conftest import tiny_model

    from mtp.models.losses import MTPLoss
    from mtp.models.module import ExportedPredictor
    torch.manual_seed(0)
    plain = tiny_model(3, 5, MTPLoss()).eval()
    hot = tiny_model(3, 5, MTPLoss(), module={"mode_temperature": 2.0})
    hot.load_state_dict(plain.state_dict())
    raster, state = torch.randint(0, 255, (4, 3, 16, 16), dtype=torch.uint8), torch.randn(4, 3)
    base = plain(raster, state)["logits"]
    assert torch.allclose(hot.eval()(raster, state)["logits"], base / 2.0)
    _, probs = ExportedPredictor(hot.eval()).eval()(raster, state)
    assert torch.allclose(probs, (base / 2.0).softmax(dim=-1), atol=1e-6)
    assert torch.allclose(hot.train()(raster, state)["logits"], plain.train()(raster, state)["logits"])   # the loss's
    with pytest.raises(ValueError, match="model.mode_temperature must be > 0"):
        tiny_model(3, 5, MTPLoss(), module={"mode_temperature": 0.0})
