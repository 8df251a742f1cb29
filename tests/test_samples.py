import numpy as np
import pytest

from mtp.data.samples import LEFT, RIGHT, STRAIGHT, SampleConfig, cut_samples
from mtp.data.scene import VEHICLE, Scene, Tracks, VectorMap


def _scene(pos, heading, valid=None, velocity=None):
    n, T, _ = pos.shape
    valid = np.ones((n, T), bool) if valid is None else valid
    tracks = Tracks(ids=[str(i) for i in range(n)], object_type=[VEHICLE] * n, position=pos, heading=heading,
                    valid=valid, size=np.tile([4.5, 2.0], (n, 1)), category=np.full(n, 2), velocity=velocity)
    return Scene("s", "test", 0.1, VectorMap({}, [], []), tracks)


def _quarter_turn(left: bool, T=80, v=8.0):
    """Drive north, then a 90-degree turn of radius 15 m starting at step 20."""
    s = np.arange(T) * 0.1 * v
    r, start = 15.0, 20 * 0.1 * v
    arc = np.clip(s - start, 0, np.pi / 2 * r)
    ang = arc / r
    sign = 1.0 if left else -1.0
    x = np.where(s < start, 0.0, sign * -(r - r * np.cos(ang)))
    y = np.where(s < start, s, start + r * np.sin(ang))
    after = np.maximum(s - start - np.pi / 2 * r, 0)
    x = x + sign * -after
    heading = np.pi / 2 + sign * ang
    return _scene(np.stack([x, y], -1)[None], heading[None])


def test_future_in_actor_frame_and_label():
    for left, label in ((True, LEFT), (False, RIGHT)):
        s = cut_samples(_quarter_turn(left), SampleConfig(horizon=50, stride=5, history_steps=10))
        row = int(np.flatnonzero(s["t"] == 15)[0])
        fut = s["future"][row]
        assert fut[0, 0] == pytest.approx(0.8, abs=1e-6) and abs(fut[0, 1]) < 1e-6  # 0.1 s at 8 m/s, straight ahead
        assert (fut[-1, 1] > 5.0) if left else (fut[-1, 1] < -5.0)                   # +y is the actor's left
        assert s["maneuver"][row] == label
        hist = s["history"][row]
        assert hist[-1] == pytest.approx([-0.8, 0.0], abs=1e-6)                     # 0.1 s behind
        assert s["state"][row, 0] == pytest.approx(8.0, rel=1e-3)                    # speed from displacement
    straight = cut_samples(_quarter_turn(True), SampleConfig(horizon=10, stride=1))
    assert straight["maneuver"][straight["t"] == 10][0] == STRAIGHT


def test_static_actor_removed_and_threshold_configurable():
    T = 80
    pos = np.zeros((2, T, 2))
    pos[1, :, 0] = np.arange(T) * 0.02  # creeps 0.2 m/s: 1.4 m over the 7 s window
    scene = _scene(pos, np.zeros((2, T)))
    assert len(cut_samples(scene, SampleConfig(horizon=60))["t"]) == 0
    kept = cut_samples(scene, SampleConfig(horizon=60, static_min_displacement_m=1.0))
    assert set(kept["track_index"]) == {1}


def test_missing_previous_step_is_imputed_and_flagged_never_nan():
    T = 75
    pos = np.zeros((1, T, 2))
    pos[0, :, 0] = np.arange(T) * 1.0
    valid = np.ones((1, T), bool)
    valid[0, :10] = False  # the track starts at step 10
    pos[0, :10] = np.nan
    head = np.zeros((1, T))
    head[0, :10] = np.nan
    s = cut_samples(_scene(pos, head, valid), SampleConfig(horizon=60, stride=1, history_steps=10))
    first = s["t"] == 10
    assert s["state_imputed"][first].all()
    assert not s["state_imputed"][s["t"] == 12].any()   # a shorter window is used when there is one
    assert np.isfinite(s["state"]).all() and np.isfinite(s["history"]).all()
    assert not s["history_valid"][first].any()


def test_partial_future_kept_with_mask_when_allowed():
    T = 75
    pos = np.zeros((1, T, 2))
    pos[0, :, 0] = np.arange(T) * 1.0
    valid = np.ones((1, T), bool)
    valid[0, 60:] = False
    scene = _scene(pos, np.zeros((1, T)), valid)
    assert len(cut_samples(scene, SampleConfig(horizon=60, stride=1))["t"]) == 0
    s = cut_samples(scene, SampleConfig(horizon=60, stride=100, require_full_future=False))
    assert s["future_valid"][0].sum() == 49 and (s["future"][0, 49:] == 0).all()


def test_nan_where_valid_is_reported():
    T = 75
    pos = np.zeros((1, T, 2))
    pos[0, :, 0] = np.arange(T) * 1.0
    pos[0, 40] = np.nan  # claimed valid, but NaN
    with pytest.raises(ValueError, match="NaN"):
        cut_samples(_scene(pos, np.zeros((1, T))), SampleConfig(horizon=60, stride=1))


def test_bad_sample_config_is_rejected():
    with pytest.raises(ValueError, match="horizon"):
        SampleConfig(horizon=0)
    with pytest.raises(ValueError, match="actors"):
        SampleConfig(actors="everyone")


def test_true_label_probabilities_on_the_synthetic_world(synthetic_scene):
    s = cut_samples(synthetic_scene, SampleConfig())
    probs, label = s["maneuver_probs"], s["maneuver"]
    assert np.isfinite(probs).all() and np.allclose(probs.sum(1), 1.0, atol=1e-5)
    # A turn completed within the horizon had a chance under the truth; most labelled turns do
    # complete (the rest are still inside the intersection at t + H, past 30 degrees).
    turns = label != STRAIGHT
    completed = turns & (probs[:, STRAIGHT] < 1.0)
    assert completed.sum() >= 0.5 * turns.sum() > 0
    assert (probs[completed, label[completed]] > 0).all()
    # Actors that go straight with certainty under the truth are mostly labelled straight.
    certain = probs[:, STRAIGHT] == 1.0
    assert certain.any() and (label[certain] == STRAIGHT).mean() > 0.9
