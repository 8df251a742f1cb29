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

from mtp.hardware import EVAL_PRECISIONS, TRAINER_PRECISIONS, eval_batch_size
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


# Keys that hold a list: a single value given for one (``data.source.locations=DR_USA_Roundabout_FT``, no
# brackets) is read as a one-item list, not letter by letter; where the list has a fixed length it is refused.
# ``*`` stands for any key (the sources of a mix).
LIST_KEYS = {"data.source.locations": None, "data.sources.*.source.locations": None, "data.samples.actor_types": None,
             "data.sources.*.samples.actor_types": None, "data.train_on": None, "model.inputs": None,
             "model.head.hidden": None, "trusted_targets": None, "metrics.metrics.trajectory.ks": None,
             "metrics.metrics.difficulty.edges": None, "data.source.traffic.maneuver_probs": 3,
             "data.split.ratios": 3, "data.sources.*.split.ratios": 3, "raster.actor_position": 2,
             "model.state_scale": 3}


def _list_paths(cfg, pattern: str, prefix: str = ""):
    head, _, rest = pattern.partition(".")
    keys = [k for k in cfg.keys()] if head == "*" else [head]
    for k in keys:
        if k not in cfg:
            continue
        path = f"{prefix}{k}"
        if not rest:
            yield cfg, k, path
        elif isinstance(cfg.get(k), DictConfig):
            yield from _list_paths(cfg[k], rest, path + ".")


def lists_as_lists(cfg: DictConfig) -> None:
    """A single value where :data:`LIST_KEYS` names a list becomes a one-item list (in place), or,
    for a list of fixed length, one line naming the key and what was expected."""
    from omegaconf import ListConfig, open_dict

    for pattern, length in LIST_KEYS.items():
        for node, key, path in list(_list_paths(cfg, pattern)):
            value = node._get_node(key)
            if value is None or value._is_none() or value._is_missing() or value._is_interpolation() \
                    or isinstance(value, (ListConfig, DictConfig)):
                continue
            if length is not None:
                raise ValueError(f"{path}: expected a list of {length} values ([a, b{', c' if length == 3 else ''}]), "
                                 f"got {node[key]!r}")
            with open_dict(node):
                node[key] = [node[key]]


def precheck(cfg: DictConfig) -> None:
    """Refuse what the composed ``cfg`` alone shows to be impossible, naming the key (one line);
    single values of list keys become one-item lists (:func:`lists_as_lists`)."""
    lists_as_lists(cfg)
    if "modes" in cfg and (not isinstance(cfg.modes, int) or cfg.modes < 1):
        raise ValueError(f"modes must be an integer >= 1 (modes=1 is STP), got {cfg.modes}")
    if "horizon" in cfg and (not isinstance(cfg.horizon, int) or cfg.horizon < 1):
        raise ValueError(f"horizon must be an integer >= 1, got {cfg.horizon}")
    threads = cfg.get("threads")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int) or threads < 1):
        raise ValueError(f"threads must be a number of CPU threads >= 1 or null (torch's default), got {threads!r}")
    trainer = cfg.get("trainer")
    if trainer is not None and str(trainer.get("precision", "32-true")) not in TRAINER_PRECISIONS:
        raise ValueError(f"trainer.precision must be one of {', '.join(TRAINER_PRECISIONS)}, "
                         f"got '{trainer.precision}'")
    evaluation = cfg.get("evaluation")
    if evaluation is not None and str(evaluation.get("precision", "auto")) not in EVAL_PRECISIONS:
        raise ValueError(f"evaluation.precision must be auto, 32 or bf16, got '{evaluation.precision}'")
    if evaluation is not None and "batch_size" in evaluation:
        eval_batch_size(evaluation.batch_size, "cpu")     # auto or a number >= 1
    if cfg.get("data") is not None and cfg.get("raster") is not None:
        if "horizon" in cfg and cfg.data.samples.horizon != cfg.horizon:
            raise ValueError(f"data.samples.horizon ({cfg.data.samples.horizon}) must equal horizon ({cfg.horizon})")
        for key in ("batch_size", "num_workers"):
            if cfg.data.loader[key] < (1 if key == "batch_size" else 0):
                raise ValueError(f"data.loader.{key} is {cfg.data.loader[key]}")
        for run in source_runs(cfg).values():
            dataset_spec(run)
            unseen = (run.data.get("source") or {}).get("unseen_locations")
            if unseen and not run.data.split.get("official"):
                names = ",".join([unseen] if isinstance(unseen, str) else [str(u) for u in unseen])
                raise ValueError(f"data.source.unseen_locations=[{names}] needs "
                                 f"data.split.official=true: the source puts their recordings in the test split, "
                                 f"and a split by scene would train on them")
        mix_weights(cfg.data)
    if cfg.get("model") is not None and cfg.get("baseline") is None:
        _check_optimizer(cfg.model)
