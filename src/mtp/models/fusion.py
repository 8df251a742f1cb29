"""Inference with batch norm folded into the convolution before it.

In evaluation a ``BatchNorm2d`` is a fixed per-channel affine map, so a convolution followed by one is the same
function as a single convolution with scaled weights and a bias (``torch.nn.utils.fusion.fuse_conv_bn_eval``).
On a CPU the batch norm and ReLU6 passes over the activations are memory-bound and cost about as much as the
convolutions (docs/BENCHMARKS.md, "Evaluation"); folding removes the batch norms and lets the ReLU6 after them work
in place. The predictions equal the unfolded model's up to float rounding (tested to 1e-4 m).

The folding swaps modules inside the model's own ``nn.Sequential`` containers, so the model object — and any state
a wrapper keeps on it (the lane-following counts) — stays the same: :func:`batch_norm_folded` for the time of a
``with`` block (the modules put back after), :func:`fold_batch_norm_` for good (a model kept only to predict).
"""
from __future__ import annotations

import contextlib

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval


def _swaps(model: nn.Module) -> list[tuple[nn.Module, str, nn.Module, nn.Module]]:
    """(container, name, module now, module folded) for every swap that folding ``model`` makes (``model`` in eval
    mode): every ``nn.BatchNorm2d`` that directly follows an ``nn.Conv2d`` in an ``nn.Sequential`` goes into the
    convolution (which keeps its class, e.g. ``StridedDepthwiseConv2d``) and becomes ``nn.Identity``. Batch norms
    elsewhere, subclasses (timm's ``BatchNormAct2d``) and those without running statistics stay."""
    out = []
    for seq in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        names = list(seq._modules)
        for a, b in zip(names, names[1:]):
            conv, bn = seq._modules[a], seq._modules[b]
            if (isinstance(conv, nn.Conv2d) and type(bn) is nn.BatchNorm2d and bn.track_running_stats
                    and conv.out_channels == bn.num_features and conv.padding_mode == "zeros"):
                out += [(seq, a, conv, fuse_conv_bn_eval(conv, bn)), (seq, b, bn, nn.Identity())]
    return out


def _following_activations(swaps) -> list[nn.Module]:
    """The ReLU / ReLU6 right after each folded batch norm (its input is then the folded convolution's own output,
    so it may work in place)."""
    acts = []
    for seq, name, old, _ in swaps:
        if isinstance(old, nn.BatchNorm2d):
            names = list(seq._modules)
            k = names.index(name) + 1
            if k < len(names) and isinstance(seq._modules[names[k]], (nn.ReLU6, nn.ReLU)):
                acts.append(seq._modules[names[k]])
    return acts


def _fold(model: nn.Module):
    """Fold ``model`` (put in eval mode) in place: (how many batch norms, a function that puts everything back)."""
    model.eval()
    swaps = _swaps(model)
    acts = [(act, act.inplace) for act in _following_activations(swaps)]
    for act, _ in acts:
        act.inplace = True
    for seq, name, _, new in swaps:
        seq._modules[name] = new

    def undo() -> None:
        for seq, name, old, _ in swaps:
            seq._modules[name] = old
        for act, inplace in acts:
            act.inplace = inplace

    return sum(isinstance(old, nn.BatchNorm2d) for _, _, old, _ in swaps), undo


def fold_batch_norm_(model: nn.Module) -> int:
    """Fold ``model``'s batch norms into their convolutions for good (see :func:`_swaps`; ``model`` is put in eval
    mode); returns how many."""
    return _fold(model)[0]


@contextlib.contextmanager
def batch_norm_folded(model: nn.Module):
    """``with batch_norm_folded(model) as n:`` — ``model`` (in eval mode) predicts with its ``n`` batch norms folded
    into their convolutions; afterwards its own modules and settings are back, unchanged."""
    n, undo = _fold(model)
    try:
        yield n
    finally:
        undo()
