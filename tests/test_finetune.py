"""Fine-tuning (``init_from=<ckpt>``): a new run starts from another run's weights only — read as
data, nothing of its config built; optimizer, schedule and step start afresh; the head re-initialised
where its shape differs, saying so; a raster- or backbone-incompatible checkpoint refused with what
differs, before any precompute. ``model.freeze_backbone_steps`` keeps the backbone fixed at first."""
import logging

import pytest
import torch

from conftest import train_cfg
from mtp.run.builders import build_model, init_weights
from mtp.run.checkpoints import CheckpointMismatch
from mtp.run.train import train


def _state(path):
    return torch.load(path, weights_only=True)


def test_init_from_loads_the_weights_not_the_optimizer(tmp_path, shared_data_dir, tiny_ckpt):
    source = _state(tiny_ckpt)                                     # MTP-disp M=2 after 2 steps
    cfg = train_cfg(tmp_path / "ft", shared_data_dir, "loss=mtp_disp", "modes=2", f"init_from={tiny_ckpt}",
                    "trainer.max_steps=1", "trainer.limit_val_batches=1", "logger=none")
    model = build_model(cfg)
    record = init_weights(model, tiny_ckpt, cfg)
    assert record["loaded"] == ["backbone", "head"] and record["global_step"] == 2
    mine = model.state_dict()
    assert all(torch.equal(mine[k], v) for k, v in source["state_dict"].items())
    result = train(cfg)
    assert result["init_from"]["checkpoint"] == str(tiny_ckpt.resolve()) and result["global_step"] == 1
    assert result["config"]["init_from"] == str(tiny_ckpt)        # recorded in the new run's config
    after = _state(tmp_path / "ft" / "checkpoints" / "last.ckpt")
    assert after["global_step"] == 1                               # the step starts afresh ...
    adam = after["optimizer_states"][0]["state"]
    assert adam and all(int(s["step"]) == 1 for s in adam.values())   # ... and so does Adam's state
    assert after["lr_schedulers"][0]["last_epoch"] == 1


def test_another_mode_count_reinitialises_the_head_and_says_so(tmp_path, shared_data_dir, tiny_ckpt, caplog):
    source = _state(tiny_ckpt)["state_dict"]
    cfg = train_cfg(tmp_path / "m3", shared_data_dir, "loss=mtp_disp", "modes=3", "logger=none")
    model = build_model(cfg)
    with caplog.at_level(logging.INFO, logger="mtp.run.builders"):
        record = init_weights(model, tiny_ckpt, cfg)
    assert record["loaded"] == ["backbone"] and record["head"] == "re-initialised: modes 2 -> 3"
    assert "head re-initialised: modes 2 -> 3" in caplog.text
    mine = model.state_dict()
    assert all(torch.equal(mine[k], v) for k, v in source.items() if k.startswith("backbone."))
    mdn = build_model(train_cfg(tmp_path / "mdn", shared_data_dir, "loss=mdn", "modes=2", "logger=none"))
    record = init_weights(mdn, tiny_ckpt, train_cfg(tmp_path / "mdn", shared_data_dir, "loss=mdn", "modes=2"))
    assert record["loaded"] == ["backbone"] and record["head"].startswith("re-initialised: head.")   # covariances


@pytest.mark.parametrize("override,difference", [
    ("raster.size=32", r"raster\.size: 64 -> 32"),
    ("backbone.width=8", r"backbone\.width: 16 -> 8"),
    ("model.inputs=[state]", r"model\.inputs: \['raster', 'state'\] -> \['state'\]"),
])
def test_an_incompatible_checkpoint_is_refused_before_any_work(tmp_path, tiny_ckpt, override, difference):
    data = tmp_path / "data"
    extra = ["raster.resolution=1.875"] if override.startswith("raster") else []
    with pytest.raises(CheckpointMismatch, match=rf"init_from: .* was trained with another .*{difference}"):
        train(train_cfg(tmp_path / "run", data, f"init_from={tiny_ckpt}", override, *extra, "logger=none"))
    assert not data.exists()


def test_a_file_that_is_no_checkpoint_is_refused(tmp_path, shared_data_dir):
    bad = tmp_path / "notes.ckpt"
    bad.write_text("not a checkpoint")
    with pytest.raises(ValueError, match="not a readable checkpoint"):
        train(train_cfg(tmp_path / "run", tmp_path / "data", f"init_from={bad}", "logger=none"))


def test_a_frozen_backbone_keeps_its_weights_and_statistics(tmp_path, shared_data_dir, tiny_ckpt):
    source = _state(tiny_ckpt)["state_dict"]
    train(train_cfg(tmp_path / "frozen", shared_data_dir, "loss=mtp_disp", "modes=2", f"init_from={tiny_ckpt}",
                    "model.freeze_backbone_steps=3", "trainer.max_steps=3", "trainer.limit_val_batches=1",
                    "logger=none", "model.optimizer.lr=1e-2"))
    after = _state(tmp_path / "frozen" / "checkpoints" / "last.ckpt")["state_dict"]
    backbone = [k for k in source if k.startswith("backbone.")]
    assert any("running_mean" in k for k in backbone)
    assert all(torch.equal(after[k], source[k]) for k in backbone)          # weights and BN statistics
    assert not all(torch.equal(after[k], source[k]) for k in source if k.startswith("head."))
    with pytest.raises(ValueError, match="model.freeze_backbone_steps must be >= 0"):
        build_model(train_cfg(tmp_path / "neg", shared_data_dir, "model.freeze_backbone_steps=-1"))


def test_a_resumed_fine_tune_does_not_load_init_from_again(tmp_path, shared_data_dir, tiny_ckpt, caplog):
    common = ["loss=mtp_disp", "modes=2", f"init_from={tiny_ckpt}", "trainer.limit_val_batches=1", "logger=none"]
    run = tmp_path / "ft"
    train(train_cfg(run, shared_data_dir, *common, "trainer.max_steps=2"))
    with caplog.at_level(logging.INFO, logger="mtp.run.train"):
        result = train(train_cfg(run, shared_data_dir, *common, "trainer.max_steps=4"))
    assert result["global_step"] == 4 and "init_from" not in result and "is not applied again" in caplog.text
