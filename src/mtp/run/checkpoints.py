"""Checkpoints are data, never code.

- :func:`load_checkpoint` reads with ``torch.load(weights_only=True)``: tensors, numbers, strings and
  plain containers only; a pickled object that would import or call anything (``os.system``, …) is
  refused by torch's restricted unpickler before it runs. Our checkpoints hold exactly such data:
  Lightning's state (weights, optimizer, loops, callbacks), the hyperparameters as plain lists, and
  ``mtp_config``, the resolved run config as a plain dict.
- :func:`check_targets`: before anything from a saved config is built, every ``_target_`` in it must
  be one of this project's classes (``mtp.``), a torch optimizer or scheduler (``torch.optim.``) or
  ``torchmetrics.MetricCollection`` — or start with a prefix the *current* config trusts
  (``trusted_targets``; a checkpoint cannot extend its own trust). Lightning's trainer, logger and
  callback nodes may name ``lightning.`` classes; nothing in them is ever built from a checkpoint.

Every refusal is one line naming the file, and nothing of the checkpoint has run by then.
"""
from __future__ import annotations

from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

TRUSTED = ("mtp.", "torch.optim.", "torchmetrics.MetricCollection")
LIGHTNING_NODES = ("trainer", "callbacks", "logger")   # may name lightning.* (never built from a checkpoint)


class CheckpointMismatch(ValueError):
    """A checkpoint and the data or model it is combined with do not fit (raster, horizon, config)."""


class UnsafeCheckpoint(ValueError):
    """A checkpoint that holds code or names a class outside the allow-list."""


def check_targets(config, source: str, trusted=()) -> None:
    """Refuse ``config`` (a saved run config) if any ``_target_`` in it is outside the allow-list
    (see the module docstring); ``trusted``: extra prefixes the current run trusts."""
    allowed = TRUSTED + tuple(str(t) for t in trusted)

    def walk(node, path: str, top: str | None):
        if isinstance(node, dict):
            target = node.get("_target_")
            if target is not None:
                ok = allowed + (("lightning.",) if top in LIGHTNING_NODES else ())
                if not isinstance(target, str) or not target.startswith(ok):
                    raise UnsafeCheckpoint(
                        f"{source}: refusing to build '{target}' (at {path or '<root>'}._target_): a checkpoint may only "
                        f"build classes of mtp (and torch.optim, torchmetrics.MetricCollection); nothing was run. "
                        f"If you trust it, add its prefix to trusted_targets")
            for k, v in node.items():
                walk(v, f"{path}.{k}" if path else str(k), top if top is not None else str(k))
        elif isinstance(node, (list, tuple)):
            for i, v in enumerate(node):
                walk(v, f"{path}[{i}]", top)

    walk(config, "", None)


def _first_line(e: BaseException) -> str:
    for line in str(e).splitlines():
        if "GLOBAL" in line or "Unsupported" in line:
            return line.strip()
    text = str(e).strip().splitlines()
    return (text[0][:160] if text else type(e).__name__).rstrip(".")


def read_checkpoint(path) -> dict:
    """The checkpoint dict, loaded as data only (``weights_only=True``); one-line errors."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"ckpt_path: no checkpoint at '{path}'")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # torch raises UnpicklingError, RuntimeError, EOFError, KeyError, … for bad files
        if "GLOBAL" in str(e) or "Unsupported" in str(e):
            raise UnsafeCheckpoint(f"{path}: refused: the file holds pickled objects beyond tensors and plain data, "
                                   f"which could run code when loaded ({_first_line(e)}); nothing was run. "
                                   f"(Checkpoints written before 2026-12-15 hold OmegaConf objects: retrain.)") from None
        raise ValueError(f"{path}: not a readable checkpoint (truncated, or not a torch checkpoint: "
                         f"{type(e).__name__}: {_first_line(e)})") from None
    if not isinstance(ckpt, dict) or not isinstance(ckpt.get("mtp_config"), dict) or not ckpt["mtp_config"]:
        raise ValueError(f"{path}: not an mtp checkpoint (no saved run config)")
    return ckpt


def load_checkpoint(path, trusted=()) -> tuple[dict, DictConfig]:
    """(checkpoint dict, its saved run config), read as data and checked before anything is built."""
    ckpt = read_checkpoint(path)
    check_targets(ckpt["mtp_config"], str(path), trusted)
    return ckpt, OmegaConf.create(ckpt["mtp_config"])


# What decides a model and its inputs: a run may only resume from a checkpoint that agrees on these.
RESUME_KEYS = ("modes", "horizon", "model", "loss", "backbone", "raster", "data")
RESUME_IGNORE = ("data.loader", "data.store.dir", "model.optimizer", "model.scheduler", "model.metrics",
                 "model.channels_last", "model.compile")


# Settings added after checkpoints were first written: a saved config without one had its default.
ADDED_DEFAULTS = {"model.kinematic_prior": "none", "model.inputs": ["raster", "state"]}


def config_differences(saved: dict, current: dict, keys=RESUME_KEYS, ignore=RESUME_IGNORE) -> list[str]:
    """``key: saved -> current`` for every leaf of ``keys`` that differs (``ignore``d subtrees aside;
    a setting of :data:`ADDED_DEFAULTS` missing from ``saved`` counts as its default)."""
    out = []

    def walk(a, b, path):
        if any(path == i or path.startswith(i + ".") for i in ignore):
            return
        if a is None and path in ADDED_DEFAULTS:
            a = ADDED_DEFAULTS[path]
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{path}.{k}" if path else k)
        elif a != b:
            out.append(f"{path}: {a!r} -> {b!r}")

    for k in keys:
        walk(saved.get(k), current.get(k), k)
    return out
