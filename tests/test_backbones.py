"""The timm contract of backbones: registry, names, pooled width vs num_features, in_chans, kwargs."""
import copy
from functools import partial

import pytest
import torch
from conftest import compose
from torch import nn

from mtp.models.backbones import create_backbone, list_backbones, pooled_width, register_backbone
from mtp.models.head import MultiModalHead
from mtp.models.losses import MTPLoss
from mtp.models.module import TrajectoryPredictor


@pytest.mark.parametrize("name", list_backbones())
def test_registered_backbones_keep_the_contract(name):
    b = create_backbone(name, in_chans=4).eval()
    x = torch.rand(2, 4, 64, 64)
    with torch.no_grad():
        feats = b.forward_features(x)
        pooled = b(x)
        assert torch.allclose(b.forward_head(feats, pre_logits=True), pooled)
    assert feats.shape[1] == b.num_features and pooled.shape == (2, pooled_width(b))
    assert b.default_cfg["architecture"] == name and b.default_cfg["input_size"][0] == 4


def test_list_backbones_pattern_and_duplicates_refused():
    assert list_backbones("mobilenet*") == ["mobilenetv2_050", "mobilenetv2_100"]
    assert list_backbones("nothing*") == []

    def tiny_cnn(in_chans=3, pretrained=False):  # same name as a built-in
        return nn.Identity()

    with pytest.raises(ValueError, match="'tiny_cnn' is already registered"):
        register_backbone(tiny_cnn)
    with pytest.raises(ValueError, match="has no pretrained weights"):
        create_backbone("tiny_cnn", pretrained=True)
    with pytest.raises(ValueError, match="unknown backbone 'resnet9000'"):
        create_backbone("resnet9000")


class ConvHeadNet(nn.Module):
    """Like timm's mobilenetv3 with num_classes=0: a 96-channel feature map, then pooling and a
    1x1 conv head to 160 (timm: 960 -> 1280), so num_features != the pooled output's width."""

    def __init__(self, in_chans=3, pretrained=False):
        super().__init__()
        self.num_features, self.head_hidden_size = 96, 160
        self.features = nn.Conv2d(in_chans, 96, 3, 4, 1)
        self.conv_head = nn.Conv2d(96, 160, 1)
        self.pretrained_cfg = {"architecture": "conv_head_net", "input_size": (3, 224, 224)}

    def forward_features(self, x):
        return self.features(x)

    def forward_head(self, x, pre_logits=True):
        return self.conv_head(x.mean((2, 3), keepdim=True)).flatten(1)

    def forward(self, x):
        return self.forward_head(self.forward_features(x))


def test_head_is_sized_by_the_pooled_width_not_num_features():
    model = TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                                optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32)
    assert model.head.mlp[0].in_features == 160 + 3
    out = model(torch.zeros(2, 3, 32, 32, dtype=torch.uint8), torch.zeros(2, 3))
    assert out["traj"].shape == (2, 2, 5, 2)


def test_kinematic_prior_adds_the_constant_velocity_rollout():
    def build(prior):
        torch.manual_seed(0)
        return TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                                   optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32,
                                   kinematic_prior=prior).eval()
    raster, state = torch.randint(0, 255, (2, 3, 32, 32), dtype=torch.uint8), torch.tensor([[8.0, 1.0, 0.1],
                                                                                              [0.0, 0.0, 0.0]])
    plain, prior = build("none")(raster, state), build("cv")(raster, state)
    offset = prior["traj"] - plain["traj"]                    # same weights: the difference is the rollout
    assert torch.allclose(offset[0, :, :, 0], 8.0 * 0.1 * torch.arange(1, 6.0).expand(2, 5))
    assert torch.all(offset[0, :, :, 1] == 0) and torch.all(offset[1] == 0)   # along +x only; at rest none
    assert torch.equal(prior["logits"], plain["logits"])
    from mtp.models.module import ExportedPredictor

    traj, probs = ExportedPredictor(build("cv"))(raster, state)     # what export traces carries the prior
    assert torch.allclose(traj, prior["traj"]) and torch.allclose(probs, prior["logits"].softmax(-1))
    with pytest.raises(ValueError, match="kinematic_prior"):
        build("ukf")


def test_an_infinite_state_scale_leaves_that_quantity_out():
    def build(scale):
        torch.manual_seed(0)
        return TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                                   optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32, state_scale=scale,
                                   inputs=("state",), kinematic_prior="cv").eval()
    raster = torch.zeros(2, 3, 32, 32, dtype=torch.uint8)
    a, b = torch.tensor([[8.0, 3.0, 0.1], [8.0, 3.0, 0.1]]), torch.tensor([[8.0, -6.0, 0.1], [8.0, 0.0, 0.1]])
    blind, seeing = build([1.0, float("inf"), 1.0]), build([1.0, 1.0, 1.0])
    assert torch.equal(blind(raster, a)["traj"], blind(raster, b)["traj"])          # the acceleration is not seen
    assert not torch.allclose(seeing(raster, a)["traj"], seeing(raster, b)["traj"])  # with a finite scale it is
    assert not torch.equal(blind(raster, a)["traj"], blind(raster, a * torch.tensor([2.0, 1.0, 1.0]))["traj"])
    for bad in ([1.0, 0.0, 1.0], [1.0, 1.0], [1.0, -2.0, 1.0]):
        with pytest.raises(ValueError, match="state_scale"):
            build(bad)


def test_input_ablations_state_only_and_raster_only():
    from mtp.models.module import ExportedPredictor

    def build(inputs):
        return TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                                   optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32, inputs=inputs).eval()
    raster, state = torch.randint(0, 255, (3, 3, 32, 32), dtype=torch.uint8), torch.rand(3, 3)
    state_only, raster_only = build(["state"]), build(["raster"])
    assert state_only.head.mlp[0].in_features == 3 and raster_only.head.mlp[0].in_features == 160
    calls = []
    state_only.backbone.register_forward_hook(lambda *a: calls.append(1))
    out = state_only(raster, state)
    assert not calls and out["traj"].shape == (3, 2, 5, 2)                 # the backbone is not run
    assert torch.equal(state_only(torch.zeros_like(raster), state)["traj"], out["traj"])   # raster ignored
    assert torch.equal(raster_only(raster, torch.zeros_like(state))["traj"], raster_only(raster, state)["traj"])
    for model in (state_only, raster_only):
        traj, _ = ExportedPredictor(model)(raster, state)
        assert torch.allclose(traj, model(raster, state)["traj"])
    with pytest.raises(ValueError, match="model.inputs"):
        build(["lidar"])


def test_history_input_is_the_departure_from_constant_velocity_and_reaches_the_head():
    from mtp.models.module import ExportedPredictor, history_input, model_args

    speed = torch.tensor([[10.0, 0.0, 0.0], [4.0, 0.0, 0.0]])
    back = torch.arange(4, 0, -1.0) * 0.1                                 # P = 4: 0.4 ... 0.1 s before t
    smooth = torch.stack([-speed[:, :1] * back, torch.zeros(2, 4)], -1)   # on the CV line: (B, P, 2)
    valid = torch.ones(2, 4, dtype=torch.bool)
    feats = history_input(speed, smooth, valid)
    assert feats.shape == (2, 12) and torch.allclose(feats[:, :8], torch.zeros(2, 8), atol=1e-6)
    assert torch.equal(feats[:, 8:], torch.ones(2, 4))
    bumped, gone = smooth.clone(), valid.clone()
    bumped[0, 1] += torch.tensor([0.3, -0.2])                             # a keyframe jump 0.3 s before t
    gone[1, 0] = False                                                     # 0.4 s before t not observed
    bumped[1, 0] = 99.0                                                    # ... whatever it holds
    feats = history_input(speed, bumped, gone)
    assert torch.allclose(feats[0, 2:4], torch.tensor([0.3, -0.2]))
    assert torch.allclose(feats[1, :8], torch.zeros(8), atol=1e-6)
    assert feats[1, 8] == 0 and feats[0, 8] == 1

    def build(inputs):
        torch.manual_seed(0)
        return TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                                   optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32, inputs=inputs,
                                   kinematic_prior="cv", history_steps=4).eval()
    model = build(["state", "history"])
    assert model.head.mlp[0].in_features == 3 + 12 and model.extra_inputs == ("history", "history_valid")
    raster = torch.zeros(2, 3, 32, 32, dtype=torch.uint8)
    batch = {"raster": raster, "state": speed, "history": smooth, "history_valid": valid}
    a, b = model(*model_args(model, batch)), model(raster, speed, bumped, gone)
    assert not torch.allclose(a["traj"], b["traj"])                        # the head sees the history
    traj, _ = ExportedPredictor(model)(raster, speed, bumped, gone)       # and so does what export traces
    assert torch.allclose(traj, b["traj"])
    assert build(["state"]).extra_inputs == () and len(model_args(build(["state"]), batch)) == 2
    with pytest.raises(ValueError, match="history_valid"):
        model(raster, speed)
    with pytest.raises(ValueError, match="model.history_steps=4"):
        model(raster, speed, torch.zeros(2, 6, 2), torch.ones(2, 6, dtype=torch.bool))
    with pytest.raises(ValueError, match="model.inputs"):
        build(["history"])                                                 # the history alone is not a model


def test_cut_history_marks_all_but_the_last_steps_unobserved_for_a_share_of_the_rows():
    from mtp.models.module import cut_batch_history, cut_history

    valid = torch.ones(4000, 10, dtype=torch.bool)
    cut = cut_history(valid, 0.25, torch.Generator().manual_seed(0))
    kept = cut.sum(1)
    assert 0.22 < (kept < 10).float().mean() < 0.28                       # the share of rows cut
    assert set(kept[kept < 10].tolist()) == set(range(0, 10))             # 0 ... P-1 steps kept
    for row in cut[kept < 10][:50]:                                       # a prefix unobserved, the rest as it was
        k = int(row.sum())
        assert not row[:10 - k].any() and row[10 - k:].all()
    holes = valid.clone()
    holes[:, 3] = False
    assert not (cut_history(holes, 1.0) & ~holes).any()                   # never marks an unobserved step observed
    assert torch.equal(cut_history(valid, 0.0), valid)
    state = torch.tensor([[8.0, 1.5, 0.2]]).expand(4000, 3)
    torch.manual_seed(0)
    out = cut_batch_history({"history_valid": valid, "state": state, "other": 1}, 0.5)
    gone = ~out["history_valid"].any(1)
    assert gone.any() and out["other"] == 1
    # first seen at t
    assert torch.equal(out["state"][gone], torch.tensor([[8.0, 0.0, 0.0]]).expand(int(gone.sum()), 3))
    assert torch.equal(out["state"][~gone], state[~gone])
    with pytest.raises(ValueError, match="history_dropout"):
        TrajectoryPredictor(ConvHeadNet(), partial(MultiModalHead, modes=2, horizon=5, hidden=(8,)), MTPLoss(),
                            optimizer=partial(torch.optim.Adam, lr=1e-3), raster_size=32, inputs=["state", "history"],
                            history_dropout=1.5)


def test_backbone_kwargs_reach_the_backbone(tmp_path):
    from mtp.run.builders import build_model

    cfg = compose("train", ["debug=tiny", "backbone.width=8", f"paths.run_dir={tmp_path}"])
    model = build_model(cfg)
    assert model.backbone.num_features == 32 and model.head.mlp[0].in_features == 32 + 3


def test_timm_backbone_head_width():
    timm = pytest.importorskip("timm", reason="timm is optional (pip install -e '.[timm]'); "
                                              "test_head_is_sized_by_the_pooled_width_not_num_features covers the rule")
    b = create_backbone("timm/mobilenetv3_small_100", in_chans=3)
    assert b.num_features != pooled_width(b) == b(torch.rand(1, 3, 64, 64)).shape[1]
    assert timm.__version__


def test_strided_depthwise_convolutions_run_in_fp32_under_cpu_autocast_with_the_same_weights():
    """MobileNet-v2's strided depthwise convolutions are plain Conv2d weights (the state-dict keys of
    every earlier checkpoint) that compute in fp32 under CPU bf16 autocast (its bf16 backward was 3-8x
    slower, docs/BENCHMARKS.md) and return the autocast dtype; every other layer stays autocast's; no
    ReLU6 is in place (autograd cloned its input). Off (the A/B switch): autocast decides."""
    from mtp.models import backbones
    from mtp.models.backbones import StridedDepthwiseConv2d, create_backbone

    model = create_backbone("mobilenetv2_050")
    strided = [m for m in model.modules() if isinstance(m, StridedDepthwiseConv2d)]
    assert len(strided) == 4 and all(m.stride == (2, 2) and m.groups == m.in_channels for m in strided)
    assert not any(m.inplace for m in model.modules() if isinstance(m, torch.nn.ReLU6))
    plain = {k: v.shape for k, v in model.state_dict().items()}
    assert "features.2.block.1.0.weight" in plain                   # where nn.Conv2d's weight always was
    conv = strided[0]
    x = torch.rand(2, conv.in_channels, 16, 16)
    seen = []
    with torch.autocast("cpu", dtype=torch.bfloat16):
        orig = torch.nn.Conv2d._conv_forward
        torch.nn.Conv2d._conv_forward = lambda self, inp, w, b: (seen.append(inp.dtype), orig(self, inp, w, b))[1]
        try:
            y = conv(x.bfloat16())
            backbones.FP32_STRIDED_DEPTHWISE_ON_CPU = False
            z = conv(x.bfloat16())
        finally:
            backbones.FP32_STRIDED_DEPTHWISE_ON_CPU = True
            torch.nn.Conv2d._conv_forward = orig
    assert seen == [torch.float32, torch.bfloat16] and y.dtype == z.dtype == torch.bfloat16
    exact = torch.nn.functional.conv2d(x.bfloat16().float(), conv.weight, None, 2, 1, 1, conv.groups)
    assert torch.allclose(y.float(), exact, atol=1e-2, rtol=1e-2)
    # fp32: as it was
    assert torch.equal(conv(x), torch.nn.functional.conv2d(x, conv.weight, None, 2, 1, 1, conv.groups))


@pytest.mark.parametrize("name", ["mobilenetv2_050", "tiny_cnn"])
def test_folding_batch_norm_is_the_same_function_and_puts_the_model_back(name):
    """mtp.models.fusion.batch_norm_folded: inside, every conv + BatchNorm2d pair of the backbone is folded (none
    left), the strided depthwise convolutions keep their class, and it predicts what the model did (running
    statistics away from 0 / 1 after a few training passes); after, the model's own modules are back (the same
    objects, ReLU6 not in place) and predict as before; fold_batch_norm_ folds for good, the same function."""
    from mtp.models.backbones import StridedDepthwiseConv2d
    from mtp.models.fusion import batch_norm_folded, fold_batch_norm_

    torch.manual_seed(0)
    net = create_backbone(name, in_chans=5)
    for m in net.modules():
        if isinstance(m, nn.BatchNorm2d):
            m.momentum = 0.5
    x = torch.rand(6, 5, 64, 64)
    net.train()
    with torch.no_grad():
        for _ in range(3):
            net(x + torch.randn_like(x))
    net.eval()
    before = list(net.modules())
    bns = sum(isinstance(m, nn.BatchNorm2d) for m in before)
    strided = sum(isinstance(m, StridedDepthwiseConv2d) for m in before)
    with torch.no_grad():
        want = net(x)
        with batch_norm_folded(net) as n:
            assert n == bns > 0 and not any(isinstance(m, nn.BatchNorm2d) for m in net.modules())
            assert sum(isinstance(m, StridedDepthwiseConv2d) for m in net.modules()) == strided
            got = net(x)
        assert torch.allclose(got, want, rtol=1e-4, atol=1e-4)
        assert list(net.modules()) == before and torch.equal(net(x), want)
        assert not any(m.inplace for m in net.modules() if isinstance(m, nn.ReLU6))
        assert not torch.equal(want, copy.deepcopy(net).train()(x))      # the batch norms' statistics mattered
        assert fold_batch_norm_(net) == bns and torch.allclose(net(x), want, rtol=1e-4, atol=1e-4)


def test_folding_leaves_batch_norms_it_cannot_fold():
    """A batch norm after something other than a convolution and a subclass of BatchNorm2d stay; a ReLU that does
    not follow a folded pair keeps its own in-place setting; a mistake inside the block still puts the model back."""
    from mtp.models.fusion import batch_norm_folded

    class MyBN(nn.BatchNorm2d):
        pass

    model = nn.Sequential(nn.Conv2d(3, 4, 3), MyBN(4), nn.ReLU(), nn.Identity(), nn.BatchNorm2d(4), nn.ReLU(),
                          nn.Conv2d(4, 4, 1), nn.BatchNorm2d(4), nn.ReLU6()).eval()
    x = torch.rand(2, 3, 8, 8)
    with torch.no_grad():
        want = model(x)
        with batch_norm_folded(model) as n:
            assert n == 1 and isinstance(model[1], MyBN) and isinstance(model[4], nn.BatchNorm2d)
            assert isinstance(model[7], nn.Identity) and model[8].inplace and not model[2].inplace
            assert not model[5].inplace and torch.allclose(model(x), want, atol=1e-5)
        with pytest.raises(RuntimeError, match="inside"):
            with batch_norm_folded(model):
                raise RuntimeError("inside")
    assert isinstance(model[7], nn.BatchNorm2d) and not model[8].inplace
