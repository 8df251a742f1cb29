import math

import pytest
import torch

from mtp.models.baselines import CTRA, ConstantVelocity

H = 60


def state(v, a=0.0, w=0.0):
    return torch.tensor([[v, a, w]], dtype=torch.float32)


def test_constant_velocity_keeps_speed_and_heading():
    out = ConstantVelocity(H)(None, state(10.0, a=3.0, w=0.5))   # acceleration and turn rate ignored
    assert out["traj"].shape == (1, 1, H, 2) and out["logits"].shape == (1, 1)
    t = torch.arange(1, H + 1) * 0.1
    assert torch.allclose(out["traj"][0, 0, :, 0], 10 * t, atol=1e-4)
    assert torch.allclose(out["traj"][0, 0, :, 1], torch.zeros(H), atol=1e-6)


def test_ctra_constant_turn_rate_is_a_circle():
    v, w = 10.0, 0.2
    traj = CTRA(H)(None, state(v, w=w))["traj"][0, 0]
    r = v / w
    for h in (9, 59):
        t = (h + 1) * 0.1
        assert traj[h, 0].item() == pytest.approx(r * math.sin(w * t), abs=5e-3)
        assert traj[h, 1].item() == pytest.approx(r * (1 - math.cos(w * t)), abs=5e-3)


def test_ctra_brakes_to_a_stop_and_does_not_reverse():
    traj = CTRA(H)(None, state(10.0, a=-2.0))["traj"][0, 0]
    assert traj[-1, 0].item() == pytest.approx(10.0 ** 2 / (2 * 2.0), abs=1e-3)   # stops after 25 m at t = 5 s
    assert bool((traj[1:, 0] >= traj[:-1, 0] - 1e-6).all())
    assert traj[9, 0].item() == pytest.approx(10 * 1.0 - 0.5 * 2.0 * 1.0, abs=1e-3)


def test_ctra_is_batched_and_finite():
    s = torch.tensor([[0.0, 0.0, 0.0], [30.0, -9.0, 1.0], [5.0, 4.0, -0.3]])
    traj = CTRA(H)(None, s)["traj"]
    assert traj.shape == (3, 1, H, 2) and torch.isfinite(traj).all()
    assert torch.equal(traj[0], torch.zeros(1, H, 2))


def test_bad_baseline_settings():
    with pytest.raises(ValueError, match="horizon >= 1"):
        CTRA(0)
