import numpy as np
from conftest import DEBUG_WORLD

from mtp.data.scene import LEFT, RIGHT, STRAIGHT
from mtp.data.sources.synthetic import SyntheticSource
from mtp.data.sources.town import build_town
from mtp.data.sources.traffic import TrafficConfig, TrafficSim


def test_town_has_four_way_and_t_intersections_with_all_connector_kinds():
    town = build_town(np.random.default_rng(0), grid=(4, 4))
    exits = {}
    for lid in town.road_lanes:
        kinds = tuple(sorted(town.lanes[c].maneuver for c in town.lanes[lid].successors))
        exits[kinds] = exits.get(kinds, 0) + 1
    assert exits.get((LEFT, STRAIGHT, RIGHT), 0) > 0        # 4-way approach
    assert exits.get((LEFT, RIGHT), 0) > 0                  # stem of a T
    assert exits.get((STRAIGHT, RIGHT), 0) + exits.get((LEFT, STRAIGHT), 0) > 0  # T through-road
    m = town.map
    assert m.crosswalks and m.drivable_areas
    for seg in m.lanes.values():
        for s in seg.successors:
            assert seg.id in m.lanes[s].predecessors
        assert seg.is_intersection == town.lanes[seg.id].is_connector


def test_scene_is_deterministic_from_seed():
    a = SyntheticSource(**DEBUG_WORLD).load("synth-000002")
    b = SyntheticSource(**DEBUG_WORLD).load("synth-000002")
    c = SyntheticSource(**{**DEBUG_WORLD, "seed": 99}).load("synth-000002")
    np.testing.assert_array_equal(a.tracks.position, b.tracks.position)
    np.testing.assert_array_equal(a.maneuver_probs, b.maneuver_probs)
    assert a.tracks.position.shape != c.tracks.position.shape or not np.allclose(a.tracks.position, c.tracks.position)


def test_traffic_is_physical_and_multimodal():
    src = SyntheticSource(num_scenes=2, seed=0, duration_s=30.0, warmup_s=10.0, grid=(4, 4))
    scene = src.load("synth-000000")
    true = scene.meta["true_pose"]  # (N, T, 3)
    speed = np.linalg.norm(np.diff(true[..., :2], axis=1), axis=-1) / scene.dt
    # Drivers differ in their speeds, and some stop and go again.
    cruise = np.percentile(speed, 90, axis=1)
    assert cruise.std() > 1.0
    stopped = (speed < 0.2).any(1) & (speed > 5.0).any(1)
    assert stopped.sum() >= 2
    # Car following: no two vehicles overlap (centre distance below half the sum of widths).
    P = true[..., :2]
    d = np.linalg.norm(P[:, None] - P[None], axis=-1)
    d[np.arange(len(P)), np.arange(len(P))] = np.inf
    assert d.min() > 1.7
    # Turns are slower than straight driving: the lateral-acceleration limit holds.
    yaw = np.abs(np.diff(np.unwrap(true[..., 2], axis=1), axis=1)) / scene.dt
    lat = speed * yaw
    assert np.percentile(lat, 99) < 4.0
    # Maneuver probabilities are distributions, and every maneuver kind occurs.
    probs = scene.maneuver_probs
    np.testing.assert_allclose(probs.sum(-1), 1.0, atol=1e-6)
    assert (probs.max(-1) < 1).any() and (probs.max(-1) == 1).any()
    # The tracker's estimates are close to the truth but not equal to it.
    err = np.linalg.norm(scene.tracks.position - P, axis=-1)
    assert 0.0 < err.mean() < 0.2


def test_maneuver_probs_follow_the_configured_choice():
    town = build_town(np.random.default_rng(1), grid=(4, 4))
    sim = TrafficSim(town, TrafficConfig(maneuver_probs=(0.0, 0.0, 1.0)), np.random.default_rng(1))
    for _ in range(300):
        sim.step()
    probs = sim.maneuver_probs()
    checked = 0
    for d, p in zip(sim.drivers, probs):
        lane = town.lanes[d.lane]
        approach = town.lanes[lane.source_lane] if lane.is_connector else lane
        if RIGHT in {town.lanes[c].maneuver for c in approach.successors}:
            assert p[RIGHT] == 1.0  # only right turns are chosen where one exists
            checked += 1
        else:  # no right exit: the prior falls back to the exits that exist
            assert p[RIGHT] == 0.0 and p.sum() == 1.0
    assert checked > 10
