"""Test-time ablations of a predictor's inputs beyond the raster's layers.

``eval.py ablate=[…]`` names raster layers (:data:`mtp.data.raster.LAYERS`, drawn without them) and state fields
(``state.<field>``): a field left out is set to 0 in every sample's ``state`` before the model sees it (shape
(B, 3): speed m/s, acceleration m/s², heading-change rate rad/s, :mod:`mtp.data.samples`). Only the fields whose 0
is a state a vehicle can be in are offered: ``acceleration`` (holding its speed) and ``heading_rate`` (holding its
heading); ``speed`` is not (0 m/s with a moving history is no state at all).
"""
from __future__ import annotations

import torch
from torch import nn

#: the columns of a sample's ``state`` (mtp.data.samples.actor_state)
STATE_FIELDS = ("speed", "acceleration", "heading_rate")
#: the fields ``ablate=[state.<field>]`` may set to 0
ABLATABLE_STATE = ("acceleration", "heading_rate")


def split_ablation(names) -> tuple[list[str], list[str]]:
    """``ablate``'s names as (raster layers, state fields); an unknown ``state.`` field is one line."""
    layers, fields = [], []
    for name in (str(n) for n in names):
        if name.startswith("state."):
            field = name[len("state."):]
            if field not in ABLATABLE_STATE:
                raise ValueError(f"ablate: unknown state field '{name}' (one of "
                                 f"{', '.join('state.' + f for f in ABLATABLE_STATE)})")
            fields.append(field)
        else:
            layers.append(name)
    return sorted(set(layers)), sorted(set(fields), key=STATE_FIELDS.index)


class StateAblation(nn.Module):
    """``model`` with the state ``fields`` (of :data:`ABLATABLE_STATE`) set to 0 in its input: the same weights,
    the same outputs' shapes; ``extra_inputs``, ``modes`` and ``evaluation_notes`` are the model's."""

    def __init__(self, model: nn.Module, fields):
        super().__init__()
        self.model, self.fields = model, tuple(fields)
        keep = torch.ones(len(STATE_FIELDS))
        keep[[STATE_FIELDS.index(f) for f in self.fields]] = 0.0
        self.register_buffer("keep", keep, persistent=False)
        self.extra_inputs = tuple(getattr(model, "extra_inputs", ()))
        if hasattr(model, "modes"):
            self.modes = model.modes
        if hasattr(model, "evaluation_notes"):
            self.evaluation_notes = model.evaluation_notes

    def forward(self, raster: torch.Tensor, state: torch.Tensor, *extra):
        return self.model(raster, state * self.keep.to(state.dtype), *extra)
