"""Precision that fits the hardware (mtp.hardware): ``auto`` is bf16 only where the device computes it
natively, fp32 elsewhere; an explicit bf16 on a CPU without it warns once with the expected slowdown;
training, evaluation and the Predictor all resolve ``auto`` the same way and record what ran."""
import json
import logging
import re

import pytest

from conftest import compose, eval_cfg
from mtp import hardware
from mtp.hardware import cpu_bf16_native, cpu_info, eval_precision, trainer_precision


@pytest.fixture
def cpu_bf16(monkeypatch):
    """Set what this CPU is said to compute natively (MTP_CPU_BF16), and forget earlier warnings."""
    def set_to(native: bool):
        monkeypatch.setenv("MTP_CPU_BF16", "1" if native else "0")
        monkeypatch.setattr(hardware, "_WARNED", set())
    return set_to


def test_detection_agrees_with_the_cpu_flags(monkeypatch):
    monkeypatch.delenv("MTP_CPU_BF16", raising=False)
    flags = set()
    with open("/proc/cpuinfo") as f:
        for line in f:
            if line.startswith("flags"):
                flags = set(line.split(":", 1)[1].split())
                break
    assert cpu_bf16_native() == bool(flags & {"avx512_bf16", "amx_bf16"})
    info = cpu_info()
    assert info["model"] and set(info["flags"]) <= flags and ("avx2" in info["flags"]) == ("avx2" in flags)


@pytest.mark.parametrize("native,train,evaluation", [(False, "32-true", "32"), (True, "bf16-mixed", "bf16")])
def test_auto_is_bf16_only_where_it_is_native(cpu_bf16, caplog, native, train, evaluation):
    cpu_bf16(native)
    with caplog.at_level(logging.WARNING, logger="mtp.hardware"):
        assert trainer_precision("auto", "cpu") == train and eval_precision("auto", "cpu") == evaluation
        assert trainer_precision("32-true", "cpu") == "32-true" and eval_precision("32", "cpu") == "32"
    assert not caplog.records                       # auto and fp32 never warn


def test_explicit_bf16_without_native_support_warns_once_with_the_slowdown(cpu_bf16, caplog):
    cpu_bf16(False)
    with caplog.at_level(logging.WARNING, logger="mtp.hardware"):
        assert trainer_precision("bf16-mixed", "cpu") == "bf16-mixed"      # kept: the user asked for it
        trainer_precision("bf16-mixed", "cpu")
        assert eval_precision("bf16", "cpu") == "bf16"
    lines = [r.getMessage() for r in caplog.records]
    assert len(lines) == 2 and all("\n" not in x and "emulated" in x and re.search(r"[\d.]+x slower", x) for x in lines)
    assert lines[0].startswith("trainer.precision=bf16-mixed") and lines[1].startswith("evaluation.precision=bf16")
    cpu_bf16(True)
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="mtp.hardware"):
        trainer_precision("bf16-mixed", "cpu")
    assert not caplog.records


def test_bad_precisions_are_named():
    with pytest.raises(ValueError, match="trainer.precision must be one of"):
        trainer_precision("fp8", "cpu")
    with pytest.raises(ValueError, match="evaluation.precision must be auto, 32 or bf16"):
        eval_precision("16", "cpu")


@pytest.mark.parametrize("native,measured,want", [(False, "bf16-mixed", "32-true"), (True, "bf16-mixed", "bf16-mixed"),
                                                   (True, "32-true", "32-true")])
def test_the_cpu_preset_trains_in_the_precision_the_cpu_computes_fastest(tmp_path, cpu_bf16, monkeypatch, native,
                                                                         measured, want):
    """Without native bf16: fp32, never measured; with it: what the measurement answers (here set by
    MTP_CPU_PRECISION, which answers without measuring)."""
    from mtp.run import precision
    from mtp.run.builders import build_trainer

    cpu_bf16(native)
    monkeypatch.setenv("MTP_CPU_PRECISION", measured)
    monkeypatch.setattr(precision, "_measure", lambda *a, **k: pytest.fail("measured although told"))
    cfg = compose("train", ["experiment=cpu_small", f"paths.run_dir={tmp_path}", "logger=none"])
    assert cfg.trainer.precision == "auto"
    assert build_trainer(cfg).precision == want


def test_auto_measures_once_takes_the_faster_and_caches_it(tmp_path, cpu_bf16, monkeypatch, caplog):
    """On a CPU with native bf16, ``auto`` times the run's model in both precisions (the real measurement,
    on the tiny preset), takes bf16 only when it is 3 % faster, caches the answer per machine and model,
    and leaves the run's random generators as they were."""
    import torch

    from mtp.run import precision
    from mtp.run.builders import build_model

    cpu_bf16(True)
    monkeypatch.delenv("MTP_CPU_PRECISION", raising=False)
    monkeypatch.setenv("MTP_CACHE_DIR", str(tmp_path / "cache"))
    cfg = compose("train", ["debug=tiny", f"paths.run_dir={tmp_path}"])
    torch.manual_seed(7)
    expected = torch.rand(3)
    torch.manual_seed(7)
    with caplog.at_level(logging.INFO, logger="mtp.run.precision"):
        choice = precision.measured_cpu_precision(cfg, build_model, steps=1, repeats=1)
    assert torch.equal(torch.rand(3), expected)                      # the run's generators untouched
    saved = json.loads((tmp_path / "cache" / "cpu_precision.json").read_text())
    (entry,) = saved.values()
    rates = entry["samples_per_s"]
    assert entry["choice"] == choice == ("bf16-mixed" if rates["bf16-mixed"] > 1.03 * rates["32-true"] else "32-true")
    assert any(r.getMessage().startswith(f"trainer.precision=auto: {choice} on this CPU") for r in caplog.records)
    monkeypatch.setattr(precision, "_measure", lambda *a, **k: pytest.fail("measured twice"))
    assert precision.measured_cpu_precision(cfg, build_model) == choice                  # read from the cache
    for bf16, fp32, want in ((105.0, 100.0, "bf16-mixed"), (102.0, 100.0, "32-true"), (90.0, 100.0, "32-true")):
        monkeypatch.setattr(precision, "_measure", lambda *a, b=bf16, f=fp32, **k: {"bf16-mixed": b, "32-true": f})
        other = compose("train", ["debug=tiny", f"paths.run_dir={tmp_path}", f"data.loader.batch_size={int(bf16)}"])
        assert precision.measured_cpu_precision(other, build_model) == want


def test_the_precision_measurement_needs_no_trainer(tmp_path, monkeypatch):
    """``auto``'s timing builds the run's model alone: with a schedule over the run's length (the cosine of
    ``experiment=interaction``, whose length comes from the trainer) it stopped a first training on a CPU with
    no cached answer ("not attached to a `Trainer`")."""
    from mtp.run import precision
    from mtp.run.builders import build_model

    monkeypatch.delenv("MTP_CPU_PRECISION", raising=False)
    monkeypatch.setenv("MTP_CACHE_DIR", str(tmp_path / "cache"))
    cfg = compose("train", ["debug=tiny", f"paths.run_dir={tmp_path}", "model/scheduler=cosine"])
    assert precision.measured_cpu_precision(cfg, build_model, steps=1, repeats=1) in precision.CHOICES
    assert (tmp_path / "cache" / "cpu_precision.json").is_file()


def test_presets_default_to_auto():
    for experiment in ("cpu_small", "paper", "lane_following"):
        assert compose("train", [f"experiment={experiment}", "paths.run_dir=x"]).trainer.precision == "auto"
    assert compose("eval", ["paths.run_dir=x"]).evaluation.precision == "auto"


def test_evaluation_records_the_machine_and_precision(tmp_path, shared_data_dir, tiny_ckpt, cpu_bf16):
    from mtp.run.evaluate import evaluate

    cpu_bf16(False)
    evaluate(eval_cfg(tmp_path, shared_data_dir, f"ckpt_path={tiny_ckpt}"))
    hw = json.loads((tmp_path / "metrics.json").read_text())["hardware"]
    assert hw["device"] == "cpu" and hw["precision"] == "32" and hw["cpu"] == cpu_info()["model"]
    assert hw["cpu_bf16_native"] is False


def test_training_records_the_precision_it_ran(tmp_path, shared_data_dir, cpu_bf16):
    from conftest import train_cfg
    from mtp.run.train import train

    cpu_bf16(False)
    result = train(train_cfg(tmp_path, shared_data_dir, "trainer.max_steps=1", "trainer.limit_val_batches=1",
                             "logger=none", "trainer.precision=auto"))
    assert result["hardware"]["precision"] == "32-true" and result["hardware"]["device"] == "cpu"


def test_ranks_of_one_run_never_time_the_model_apart(tmp_path, cpu_bf16, monkeypatch):
    """Several processes of one run (trainer.devices > 1) must train in one precision: they take the
    flags' answer (bf16 where native) instead of each timing the model."""
    from mtp.run import precision
    from mtp.run.builders import build_trainer

    cpu_bf16(True)
    monkeypatch.delenv("MTP_CPU_PRECISION", raising=False)
    monkeypatch.setattr(precision, "_measure", lambda *a, **k: pytest.fail("a rank timed the model"))
    cfg = compose("train", ["experiment=cpu_small", "trainer.devices=2", f"paths.run_dir={tmp_path}", "logger=none"])
    assert build_trainer(cfg).precision == "bf16-mixed"


def test_the_evaluation_batch_is_small_on_a_cpu_unless_asked():
    """evaluation.batch_size: auto is 32 on a CPU (memory-bound forward pass) and 256 on a GPU; a number is itself;
    anything else is one line naming the key, before any work (eval.py's precheck)."""
    from mtp.hardware import eval_batch_size
    from mtp.run.precheck import precheck

    assert eval_batch_size("auto", "cpu") == 32 and eval_batch_size("auto", "cuda") == 256
    assert eval_batch_size(7, "cpu") == 7 and eval_batch_size(512, "cuda") == 512
    for bad in (0, -3, "big", True, 2.5):
        with pytest.raises(ValueError, match="evaluation.batch_size must be auto or a number of samples >= 1"):
            eval_batch_size(bad, "cpu")
    with pytest.raises(ValueError, match="evaluation.batch_size must be auto"):
        precheck(compose("eval", ["evaluation.batch_size=0"]))
