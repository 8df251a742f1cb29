"""The config checks that need neither torch nor Lightning, run by the entry points before their
heavy imports, so a mistyped value answers before them (timed, with the CPU, in docs/BENCHMARKS.md,
"Answers to mistakes").

:func:`precheck` looks at what can be judged from the composed config alone: ``modes``, ``horizon``,
the loader sizes, the row label, ``trainer.precision`` / ``evaluation.precision`` values, the dataset
spec of every source (samples, raster, store codec, split ratios, validation), a mix's weights and
the optimizer's and scheduler's numbers that torch would refuse (a negative learning rate or weight
decay, a step size below 1). Everything else — the objects' own constructors, the trainer's devices —
stays with :func:`mtp.run.train.check_config`, which still runs before any work. Importing this module
imports no torch and no Lightning (``tests/test_config.py`` checks it).
"""
from __future__ import annotations

from omegaconf import DictConfig

from mtp.hardware import EVAL_PRECISIONS, TRAINER_PRECISIONS
from mtp.run.configs import dataset_spec, mix_weights, source_runs

# torch.optim refuses a negative value of each, in these words (kept, so the line is the same either way)
NON_NEGATIVE = {"lr": "Invalid learning rate", "weight_decay": "Invalid weight_decay value",
                "eps": "Invalid epsilon value", "momentum": "Invalid momentum value"}


def _check_optimizer(model) -> None:
    for key, words in NON_NEGATIVE.items():
        value = (model.get("optimizer") or {}).get(key)
        if isinstance(value, (int, float)) and not isinstance(value, bool) and value < 0:
            raise ValueError(f"model.optimizer: {words}: {value} ({key} must be >= 0)")
    scheduler = model.get("scheduler") or {}
    step = scheduler.get("step_size")
    if isinstance(step, (int, float)) and not isinstance(step, bool) and step < 1:
        raise ValueError(f"model.scheduler: step_size must be >= 1, got {step}")


def precheck(cfg: DictConfig) -> None:
    """Refuse what the composed ``cfg`` alone shows to be impossible, naming the key (one line)."""
    if "modes" in cfg and (not isinstance(cfg.modes, int) or cfg.modes < 1):
        raise ValueError(f"modes must be an integer >= 1 (modes=1 is STP), got {cfg.modes}")
    if "horizon" in cfg and (not isinstance(cfg.horizon, int) or cfg.horizon < 1):
        raise ValueError(f"horizon must be an integer >= 1, got {cfg.horizon}")
    trainer = cfg.get("trainer")
    if trainer is not None and str(trainer.get("precision", "32-true")) not in TRAINER_PRECISIONS:
        raise ValueError(f"trainer.precision must be one of {', '.join(TRAINER_PRECISIONS)}, "
                         f"got '{trainer.precision}'")
    evaluation = cfg.get("evaluation")
    if evaluation is not None and str(evaluation.get("precision", "auto")) not in EVAL_PRECISIONS:
        raise ValueError(f"evaluation.precision must be auto, 32 or bf16, got '{evaluation.precision}'")
    if cfg.get("data") is not None and cfg.get("raster") is not None:
        if "horizon" in cfg and cfg.data.samples.horizon != cfg.horizon:
            raise ValueError(f"data.samples.horizon ({cfg.data.samples.horizon}) must equal horizon ({cfg.horizon})")
        for key in ("batch_size", "num_workers"):
            if cfg.data.loader[key] < (1 if key == "batch_size" else 0):
                raise ValueError(f"data.loader.{key} is {cfg.data.loader[key]}")
        for run in source_runs(cfg).values():
            dataset_spec(run)
        mix_weights(cfg.data)
    if cfg.get("model") is not None and cfg.get("baseline") is None:
        _check_optimizer(cfg.model)
