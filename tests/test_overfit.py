"""One input, two futures (a left and a right bend): MTP with M=2 fits both, ME collapses."""
import pytest
import torch
from conftest import tiny_model

from mtp.metrics.distance import AngleDistance, DisplacementDistance
from mtp.models.losses import MixtureOfExpertsLoss, MTPLoss


def _futures(H=20):
    t = torch.linspace(0.05, 1.0, H)
    x = 20.0 * t
    return torch.stack([x, 6.0 * t ** 2], -1), torch.stack([x, -6.0 * t ** 2], -1)


def _fit(loss, seed, steps=300, **model_kwargs):
    """Fit a batch of identical inputs, half with the left future and half with the right one;
    return the distances of the nearest mode end to each future's end and the probabilities."""
    torch.manual_seed(seed)
    model = tiny_model(modes=2, horizon=20, loss=loss, hidden=(64,), raster_size=16, **model_kwargs)
    left, right = _futures()
    B = 32
    raster = torch.zeros(B, 3, 16, 16, dtype=torch.uint8)
    state = torch.zeros(B, 3)
    future = torch.stack([left if i % 2 == 0 else right for i in range(B)])
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(steps):
        opt.zero_grad()
        loss(model(raster, state), future)["loss"].backward()
        opt.step()
    model.eval()
    with torch.no_grad():
        pred = model(raster[:1], state[:1])
    ends = pred["traj"][0, :, -1]
    d_left = torch.linalg.vector_norm(ends - left[-1], dim=-1)
    d_right = torch.linalg.vector_norm(ends - right[-1], dim=-1)
    return d_left, d_right, pred["logits"][0].softmax(0)


@pytest.mark.parametrize("distance", [AngleDistance(5.0), DisplacementDistance()], ids=["angle", "disp"])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_mtp_fits_one_mode_per_future(distance, seed):
    d_left, d_right, probs = _fit(MTPLoss(distance), seed)
    assert d_left.min() < 1.0 and d_right.min() < 1.0
    assert int(d_left.argmin()) != int(d_right.argmin())
    assert torch.all(probs > 0.3)  # both modes used, about half each


@pytest.mark.parametrize("seed", [0, 1])
def test_me_collapses_to_the_mean(seed):
    d_left, d_right, _ = _fit(MixtureOfExpertsLoss(), seed)
    gap = 12.0  # metres between the two futures' ends
    assert torch.all(torch.minimum(d_left, d_right) > 0.3 * gap)


def test_without_the_mode_fan_mtp_can_lose_a_mode():
    """Why the head starts its modes as a fan: from a plain (zero-bias) init one mode can win
    every future while the other never trains. Measured over seeds 0-7: a mode was lost for 4
    (angle) and 7 (displacement) of them; seed 3 is one, for both."""
    for distance in (AngleDistance(5.0), DisplacementDistance()):
        d_left, d_right, probs = _fit(MTPLoss(distance), seed=3, fan_deg=0.0, fan_speed=0.0)
        assert int(d_left.argmin()) == int(d_right.argmin())  # one mode took both futures
        assert probs.max() > 0.9
