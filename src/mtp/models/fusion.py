"""Inference copies of a model: batch norm folded into the convolution before it.

In evaluation a ``BatchNorm2d`` is a fixed per-channel affine map, so a convolution followed by one is the same
function as a single convolution with scaled weights and a bias (``torch.nn.utils.fusion.fuse_conv_bn_eval``).
On a CPU the batch norm and ReLU6 passes over the activations are memory-bound and cost about as much as the
convolutions (docs/BENCHMARKS.md, "Evaluation"); folding removes the batch norms and lets ReLU6 work in place.
The predictions equal the unfolded model's up to float rounding (tested to 1e-4 m).
"""
from __future__ import annotations

import copy

from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval


def fold_batch_norm(model: nn.Module) -> tuple[nn.Module, int]:
    """An eval-mode copy of ``model`` in which every ``nn.BatchNorm2d`` that directly follows an ``nn.Conv2d`` in
    an ``nn.Sequential`` is folded into it (the convolution keeps its class, e.g. ``StridedDepthwiseConv2d``;
    the batch norm becomes ``nn.Identity``), and an ``nn.ReLU6`` / ``nn.ReLU`` right after it works in place (on
    the convolution's own output). Batch norms elsewhere, and subclasses (timm's ``BatchNormAct2d``), stay as they
    are. Returns (copy, folded count); ``model`` is not changed."""
    out = copy.deepcopy(model).eval()
    folded = 0
    for seq in [m for m in out.modules() if isinstance(m, nn.Sequential)]:
        names = list(seq._modules)
        for i, (a, b) in enumerate(zip(names, names[1:])):
            conv, bn = seq._modules[a], seq._modules[b]
            if (isinstance(conv, nn.Conv2d) and type(bn) is nn.BatchNorm2d and bn.track_running_stats
                    and conv.out_channels == bn.num_features and conv.padding_mode == "zeros"):
                seq._modules[a] = fuse_conv_bn_eval(conv, bn)
                seq._modules[b] = nn.Identity()
                folded += 1
                act = seq._modules[names[i + 2]] if i + 2 < len(names) else None
                if isinstance(act, (nn.ReLU6, nn.ReLU)):   # its input is the folded convolution's own output
                    act.inplace = True
    return out, folded
