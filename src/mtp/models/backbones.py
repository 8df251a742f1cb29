"""Backbones created by name, timm style: ``create_backbone(name, in_chans=3, pretrained=False, **kwargs)``.

Contract (timm's): a backbone maps a raster (B, C, S, S) to pooled features (B, ``head_hidden_size``)
in ``forward``; ``forward_features`` gives the last feature map (B, ``num_features``, h, w) and
``forward_head(x, pre_logits=True)`` pools it. ``num_features`` is the feature map's width and
``head_hidden_size`` the pooled output's; they differ where a model has a conv head after pooling
(timm's mobilenetv3: 960 vs 1280), and the M-mode head is sized by :func:`pooled_width`.
``default_cfg`` holds ``architecture`` (the name), ``input_size`` (C, S, S) and ``min_input_size``.

Built in (``list_backbones()``):

- ``mobilenetv2_100``: MobileNet-v2 (Sandler et al. 2018), width 1.0, the paper's backbone;
- ``mobilenetv2_050``: the same at width 0.5 (the last 1x1 conv keeps 1280 channels, as in
  the reference architecture);
- ``tiny_cnn``: three strided convs, for tests and quick CPU runs.

``timm/<model_name>`` creates any timm model when timm is installed (``pip install -e .[timm]``,
GPU machines: timm pulls torchvision, which needs a matching torch build). A new backbone is a
function ``name(in_chans=3, pretrained=False, **kwargs) -> nn.Module`` decorated with
:func:`register_backbone`, plus ``conf/backbone/<name>.yaml``.
"""
from __future__ import annotations

import fnmatch
from typing import Callable

import torch
from torch import nn

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}


def register_backbone(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
    """Register a backbone entry point under its function name; a name already taken is refused."""
    if fn.__name__ in _REGISTRY:
        raise ValueError(f"backbone '{fn.__name__}' is already registered ({_REGISTRY[fn.__name__].__module__})")
    _REGISTRY[fn.__name__] = fn
    return fn


def list_backbones(pattern: str = "*") -> list[str]:
    """Registered backbone names matching a shell-style ``pattern`` (e.g. ``"mobilenet*"``), sorted."""
    return sorted(n for n in _REGISTRY if fnmatch.fnmatch(n, pattern))


def create_backbone(name: str, in_chans: int = 3, pretrained: bool = False, **kwargs) -> nn.Module:
    """A backbone by registered name or ``timm/<model_name>``; ``kwargs`` go to its entry point."""
    if in_chans < 1:
        raise ValueError(f"backbone.in_chans must be >= 1, got {in_chans}")
    if name.startswith("timm/"):
        return _timm_backbone(name[len("timm/"):], in_chans, pretrained, **kwargs)
    if name not in _REGISTRY:
        raise ValueError(f"backbone.name: unknown backbone '{name}'; built in: {', '.join(list_backbones())}, "
                         f"or timm/<model_name> with timm installed")
    model = _REGISTRY[name](in_chans=in_chans, pretrained=pretrained, **kwargs)
    model.default_cfg = {**getattr(model, "default_cfg", {}), "architecture": name}
    return model


def backbone_name(backbone: nn.Module) -> str:
    """The registered (or timm) name a backbone was created under."""
    cfg = getattr(backbone, "default_cfg", None) or getattr(backbone, "pretrained_cfg", None) or {}
    return str(cfg.get("architecture") or type(backbone).__name__)


def pooled_width(backbone: nn.Module) -> int:
    """Width of ``backbone(x)``: timm's ``head_hidden_size`` where the model has one, else ``num_features``."""
    width = getattr(backbone, "head_hidden_size", None) or getattr(backbone, "num_features", None)
    if not width:
        raise ValueError(f"backbone {type(backbone).__name__} declares neither head_hidden_size nor num_features")
    return int(width)


def min_input_size(backbone: nn.Module) -> int:
    """The smallest raster size S the backbone accepts (its ``default_cfg`` / timm ``pretrained_cfg``)."""
    cfg = getattr(backbone, "default_cfg", None) or getattr(backbone, "pretrained_cfg", None) or {}
    size = cfg.get("min_input_size")
    return int(size[-1]) if size else 32


def _timm_backbone(model_name: str, in_chans: int, pretrained: bool, **kwargs) -> nn.Module:
    try:
        import timm
    except ImportError as e:
        raise ValueError("backbone.name: timm/ backbones need timm (pip install -e '.[timm]')") from e
    return timm.create_model(model_name, pretrained=pretrained, in_chans=in_chans, num_classes=0, **kwargs)


def _no_weights(name: str, pretrained: bool) -> None:
    if pretrained:
        raise ValueError(f"backbone.pretrained: '{name}' has no pretrained weights (the paper trains from scratch); "
                         f"use timm/<model_name> for pretrained ones")


def _divisible(v: float, divisor: int = 8) -> int:
    """Round channels to a multiple of 8, never below 90 % of v (MobileNet convention)."""
    new = max(divisor, int(v + divisor / 2) // divisor * divisor)
    return new + divisor if new < 0.9 * v else new


# Measured on CPUs with native bf16 (docs/BENCHMARKS.md, "Training step"): under bf16 autocast, oneDNN's
# backward of a *strided* depthwise convolution is 3-8x slower than in fp32 (the first one of
# MobileNet-v2 0.5 at 128 px: 18 -> 6 ms a step), while every other convolution is faster in bf16. Such
# convolutions therefore run in fp32 under CPU autocast (their output cast back to the autocast dtype);
# elsewhere — fp32, CUDA — they run as they are. False: as autocast decides (for A/B runs).
FP32_STRIDED_DEPTHWISE_ON_CPU = True


def _autocast_dtype(device_type: str) -> torch.dtype | None:
    """The autocast dtype on ``device_type`` where autocast is on there, else None."""
    return torch.get_autocast_dtype(device_type) if torch.is_autocast_enabled(device_type) else None


class StridedDepthwiseConv2d(nn.Conv2d):
    """A depthwise convolution with stride > 1: an ``nn.Conv2d`` (the same weights and state-dict
    keys) that runs in fp32 under CPU autocast (:data:`FP32_STRIDED_DEPTHWISE_ON_CPU`)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        dtype = _autocast_dtype("cpu") if FP32_STRIDED_DEPTHWISE_ON_CPU and x.device.type == "cpu" else None
        if dtype is None or dtype == torch.float32:
            return super().forward(x)
        with torch.autocast("cpu", enabled=False):
            return super().forward(x.float()).to(dtype)


def _conv_bn(cin, cout, kernel, stride, groups=1, act=True):
    conv = StridedDepthwiseConv2d if groups > 1 and groups == cin and stride > 1 else nn.Conv2d
    layers = [conv(cin, cout, kernel, stride, kernel // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    # Not in place: autograd clones the input of an in-place ReLU6 after batch norm (10 % of a CPU step, measured)
    return nn.Sequential(*layers, nn.ReLU6()) if act else nn.Sequential(*layers)


class InvertedResidual(nn.Module):
    def __init__(self, cin: int, cout: int, stride: int, expand: int):
        super().__init__()
        hidden = cin * expand
        layers = [_conv_bn(cin, hidden, 1, 1)] if expand != 1 else []
        layers += [_conv_bn(hidden, hidden, 3, stride, groups=hidden), _conv_bn(hidden, cout, 1, 1, act=False)]
        self.block = nn.Sequential(*layers)
        self.residual = stride == 1 and cin == cout

    def forward(self, x):
        return x + self.block(x) if self.residual else self.block(x)


class _Pooled(nn.Module):
    """``features`` then global average pooling, with the timm contract's methods."""

    def forward_features(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)

    def forward_head(self, x: torch.Tensor, pre_logits: bool = True) -> torch.Tensor:
        return self.pool(x).flatten(1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.forward_head(self.forward_features(x))


class MobileNetV2(_Pooled):
    # (expansion t, channels c, repeats n, first stride s), Table 2 of Sandler et al.
    SETTINGS = ((1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2), (6, 96, 3, 1), (6, 160, 3, 2),
                (6, 320, 1, 1))

    def __init__(self, in_chans: int = 3, width: float = 1.0):
        super().__init__()
        cin = _divisible(32 * width)
        self.num_features = self.head_hidden_size = _divisible(1280 * max(1.0, width))
        self.default_cfg = {"input_size": (in_chans, 300, 300), "min_input_size": (in_chans, 32, 32)}
        layers = [_conv_bn(in_chans, cin, 3, 2)]
        for t, c, n, s in self.SETTINGS:
            cout = _divisible(c * width)
            for i in range(n):
                layers.append(InvertedResidual(cin, cout, s if i == 0 else 1, t))
                cin = cout
        layers.append(_conv_bn(cin, self.num_features, 1, 1))
        self.features = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(1)
        for m in self.modules():
            if isinstance(m, nn.Conv2d):
                nn.init.kaiming_normal_(m.weight, mode="fan_out")
            elif isinstance(m, nn.BatchNorm2d):
                nn.init.ones_(m.weight)
                nn.init.zeros_(m.bias)


class TinyCNN(_Pooled):
    def __init__(self, in_chans: int = 3, width: int = 16):
        super().__init__()
        chans = [in_chans, width, 2 * width, 4 * width]
        self.features = nn.Sequential(*[_conv_bn(a, b, 3, 2) for a, b in zip(chans[:-1], chans[1:])])
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.num_features = self.head_hidden_size = chans[-1]
        self.default_cfg = {"input_size": (in_chans, 64, 64), "min_input_size": (in_chans, 8, 8)}


@register_backbone
def mobilenetv2_100(in_chans: int = 3, pretrained: bool = False) -> nn.Module:
    _no_weights("mobilenetv2_100", pretrained)
    return MobileNetV2(in_chans, width=1.0)


@register_backbone
def mobilenetv2_050(in_chans: int = 3, pretrained: bool = False) -> nn.Module:
    _no_weights("mobilenetv2_050", pretrained)
    return MobileNetV2(in_chans, width=0.5)


@register_backbone
def tiny_cnn(in_chans: int = 3, pretrained: bool = False, width: int = 16) -> nn.Module:
    _no_weights("tiny_cnn", pretrained)
    return TinyCNN(in_chans, width)
