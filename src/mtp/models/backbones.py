"""Backbones created by name, timm style: ``create_backbone(name, in_chans, pretrained=False)``.

Every backbone maps a raster (B, C, S, S) to pooled features (B, num_features) and carries
``num_features`` and ``min_input_size`` (the smallest S it accepts). Built in:

- ``mobilenetv2_100``: MobileNet-v2 (Sandler et al. 2018), width 1.0, the paper's backbone;
- ``mobilenetv2_050``: the same at width 0.5 (the last 1x1 conv keeps 1280 channels, as in
  the reference architecture);
- ``tiny_cnn``: three strided convs, for tests and quick CPU runs.

``timm/<model_name>`` creates any timm model when timm is installed (``pip install -e .[timm]``,
GPU machines: timm pulls torchvision, which needs a matching torch build).
"""
from __future__ import annotations

from typing import Callable

import torch
from torch import nn

_REGISTRY: dict[str, Callable[..., nn.Module]] = {}


def register_backbone(fn: Callable[..., nn.Module]) -> Callable[..., nn.Module]:
    _REGISTRY[fn.__name__] = fn
    return fn


def list_backbones() -> list[str]:
    return sorted(_REGISTRY)


def create_backbone(name: str, in_chans: int = 3, pretrained: bool = False, **kwargs) -> nn.Module:
    if in_chans < 1:
        raise ValueError(f"backbone in_chans must be >= 1, got {in_chans}")
    if name.startswith("timm/"):
        return _timm_backbone(name[len("timm/"):], in_chans, pretrained, **kwargs)
    if name not in _REGISTRY:
        raise ValueError(f"backbone.name: unknown backbone '{name}'; built in: {', '.join(list_backbones())}, "
                         f"or timm/<model_name> with timm installed")
    if pretrained:
        raise ValueError(f"backbone.pretrained: '{name}' has no pretrained weights (the paper trains from scratch); "
                         f"use timm/<model_name> for pretrained ones")
    return _REGISTRY[name](in_chans=in_chans, **kwargs)


def _timm_backbone(model_name: str, in_chans: int, pretrained: bool, **kwargs) -> nn.Module:
    try:
        import timm
    except ImportError as e:
        raise ValueError("backbone.name: timm/ backbones need timm (pip install -e '.[timm]')") from e
    model = timm.create_model(model_name, pretrained=pretrained, in_chans=in_chans, num_classes=0, **kwargs)
    model.min_input_size = 32
    return model


def _divisible(v: float, divisor: int = 8) -> int:
    """Round channels to a multiple of 8, never below 90 % of v (MobileNet convention)."""
    new = max(divisor, int(v + divisor / 2) // divisor * divisor)
    return new + divisor if new < 0.9 * v else new


def _conv_bn(cin, cout, kernel, stride, groups=1, act=True):
    layers = [nn.Conv2d(cin, cout, kernel, stride, kernel // 2, groups=groups, bias=False), nn.BatchNorm2d(cout)]
    return nn.Sequential(*layers, nn.ReLU6(inplace=True)) if act else nn.Sequential(*layers)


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


class MobileNetV2(nn.Module):
    # (expansion t, channels c, repeats n, first stride s), Table 2 of Sandler et al.
    SETTINGS = ((1, 16, 1, 1), (6, 24, 2, 2), (6, 32, 3, 2), (6, 64, 4, 2), (6, 96, 3, 1), (6, 160, 3, 2),
                (6, 320, 1, 1))
    min_input_size = 32

    def __init__(self, in_chans: int = 3, width: float = 1.0):
        super().__init__()
        cin = _divisible(32 * width)
        self.num_features = _divisible(1280 * max(1.0, width))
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

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.features(x)).flatten(1)


class TinyCNN(nn.Module):
    min_input_size = 8

    def __init__(self, in_chans: int = 3, width: int = 16):
        super().__init__()
        chans = [in_chans, width, 2 * width, 4 * width]
        self.features = nn.Sequential(*[_conv_bn(a, b, 3, 2) for a, b in zip(chans[:-1], chans[1:])])
        self.pool = nn.AdaptiveAvgPool2d(1)
        self.num_features = chans[-1]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.pool(self.features(x)).flatten(1)


@register_backbone
def mobilenetv2_100(in_chans: int = 3) -> nn.Module:
    return MobileNetV2(in_chans, width=1.0)


@register_backbone
def mobilenetv2_050(in_chans: int = 3) -> nn.Module:
    return MobileNetV2(in_chans, width=0.5)


@register_backbone
def tiny_cnn(in_chans: int = 3, width: int = 16) -> nn.Module:
    return TinyCNN(in_chans, width)
