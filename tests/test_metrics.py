"""Metrics against values computed by hand on small examples."""
import math

import pytest
import torch

from mtp.metrics.calibration import ManeuverCalibration, ModeCalibration, trajectory_maneuver
from mtp.metrics.distance import AngleDistance, DisplacementDistance
from mtp.metrics.trajectory import TrajectoryMetrics, path_directions, select_mode, track_errors

H = 60


def straight(speed=10.0, h=H):
    """(1, H, 2) an actor driving along +x at ``speed``."""
    t = torch.arange(1, h + 1, dtype=torch.float32) * 0.1
    return torch.stack([speed * t, torch.zeros_like(t)], dim=-1)[None]


def logits_of(*probs):
    return torch.tensor(probs, dtype=torch.float32).log()[None]


def run(traj, probs, future, mask=None, maneuver=1, **kw):
    m = TrajectoryMetrics(future.shape[1], **kw)
    mask = torch.ones(future.shape[:2], dtype=torch.bool) if mask is None else mask
    m.update(traj, logits_of(*probs) if not isinstance(probs, torch.Tensor) else probs, future, mask,
             torch.tensor([maneuver] * len(future)))
    return m.compute()


def test_lateral_offset_is_pure_cross_track():
    future = straight()
    res = run((future + torch.tensor([0.0, 0.5]))[:, None], (1.0,), future)
    err = res["errors"]["selected"]["all"]
    for key in ("at_1s", "at_6s", "average"):
        assert err["displacement"][key] == pytest.approx(0.5, abs=1e-6)
        assert err["cross"][key] == pytest.approx(0.5, abs=1e-6)
        assert err["along"][key] == pytest.approx(0.0, abs=1e-6)


def test_longitudinal_offset_is_pure_along_track():
    future = straight()
    pred = future.clone()
    pred[..., 0] *= 0.9                                    # 10 % too slow: error 0.1 * 10 m/s * t
    res = run(pred[:, None], (1.0,), future)["errors"]["selected"]["all"]
    assert res["along"]["at_1s"] == pytest.approx(1.0 * 0.1 * 10, rel=1e-5)   # t = 1 s
    assert res["along"]["at_6s"] == pytest.approx(6.0 * 0.1 * 10, rel=1e-5)
    avg = sum(0.1 * 10 * (h + 1) * 0.1 for h in range(H)) / H
    assert res["along"]["average"] == pytest.approx(avg, rel=1e-5)
    assert res["cross"]["average"] == pytest.approx(0.0, abs=1e-6)


def test_diagonal_path_splits_the_error():
    future = straight()
    c = math.cos(math.pi / 4)
    rot = torch.tensor([[c, -c], [c, c]])
    future = future @ rot.T                                 # driving at 45 degrees
    pred = future + torch.tensor([1.0, 0.0])
    d = path_directions(future, torch.ones(1, H, dtype=torch.bool))
    assert torch.allclose(d, torch.tensor([c, c]).expand_as(d), atol=1e-6)
    e = track_errors(pred, future, d)
    assert torch.allclose(e[1], torch.full((1, H), c), atol=1e-5)
    assert torch.allclose(e[2], torch.full((1, H), c), atol=1e-5)
    assert torch.allclose(e[1] ** 2 + e[2] ** 2, e[0] ** 2, atol=1e-5)


def test_standing_ground_truth_uses_the_actor_heading():
    future = torch.zeros(1, H, 2)
    d = path_directions(future, torch.ones(1, H, dtype=torch.bool))
    assert torch.equal(d, torch.tensor([1.0, 0.0]).expand_as(d))
    e = track_errors(torch.tensor([0.3, -0.4]).expand(1, H, 2), future, d)
    assert torch.allclose(e[1], torch.full((1, H), 0.3)) and torch.allclose(e[2], torch.full((1, H), 0.4))


def test_invalid_points_are_left_out():
    future = straight()
    pred = future.clone()
    pred[:, 30:, 1] += 2.0                                  # wrong only in the second half ...
    mask = torch.ones(1, H, dtype=torch.bool)
    mask[:, 30:] = False                                    # ... which is not observed
    res = run(pred[:, None], (1.0,), future, mask)["errors"]["selected"]["all"]["displacement"]
    assert res["average"] == pytest.approx(0.0, abs=1e-6) and res["at_1s"] == pytest.approx(0.0, abs=1e-6)


def test_paper_mode_selection_and_fallback():
    probs = torch.tensor([[0.1, 0.5, 0.4], [0.19, 0.18, 0.17]])
    ade = torch.tensor([[0.5, 2.0, 1.0], [3.0, 1.0, 2.0]])
    idx, fallback = select_mode(probs, ade)
    assert idx.tolist() == [2, 0]          # row 0: mode 0 has the lowest error but p < 0.2
    assert fallback.tolist() == [False, True]  # row 1: all under 0.2 -> most probable


def test_metric_selection_fallback_and_most_probable():
    future = straight()
    modes = torch.cat([future + torch.tensor([0.0, o]) for o in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)])[None]  # (1, 6, H, 2)
    probs = torch.tensor([[0.18, 0.17, 0.165, 0.165, 0.16, 0.16]]).log()        # all < 0.2
    res = run(modes, probs, future)
    assert res["fallback"] == {"count": 1, "rate": 1.0}
    assert res["errors"]["selected"]["all"]["displacement"]["average"] == pytest.approx(1.0, abs=1e-5)
    probs = torch.tensor([[0.05, 0.25, 0.1, 0.1, 0.2, 0.3]]).log()
    res = run(modes, probs, future)
    assert res["fallback"]["count"] == 0
    assert res["errors"]["selected"]["all"]["displacement"]["average"] == pytest.approx(2.0, abs=1e-5)  # mode 1
    assert res["errors"]["most_probable"]["all"]["displacement"]["average"] == pytest.approx(6.0, abs=1e-5)


def test_leaderboard_metrics_by_hand():
    future = straight()
    modes = torch.cat([future + torch.tensor([0.0, 3.0]), future + torch.tensor([1.0, 0.0])])[None]
    res = run(modes, (0.7, 0.3), future, ks=(1, 6))
    board = res["leaderboard"]["all"]
    assert set(board) == {f"{k}_{n}" for n in (1, 2) for k in ("min_ade", "min_fde", "miss_rate", "brier_min_fde",
                                                             "nus_min_ade", "nus_miss_rate")}
    assert board["min_ade_1"] == pytest.approx(3.0) and board["min_fde_1"] == pytest.approx(3.0)
    # argoverse-api renormalises the top-k probabilities: the one mode of k = 1 has p = 1
    assert board["miss_rate_1"] == 1.0 and board["brier_min_fde_1"] == pytest.approx(3.0)
    assert board["min_ade_2"] == pytest.approx(1.0) and board["min_fde_2"] == pytest.approx(1.0)
    assert board["miss_rate_2"] == 0.0 and board["brier_min_fde_2"] == pytest.approx(1.0 + 0.7 ** 2)


def test_argoverse_and_nuscenes_min_ade_differ_where_they_should():
    """Mode A keeps 1 m off the truth until a 5 m miss at the end (ADE ~1.07, FDE 5); mode B is
    2 m off all the way and ends 0.5 m off (ADE ~1.98, FDE 0.5). Argoverse scores B, the min-FDE
    mode, and reports ITS ADE; nuScenes/Waymo take the smaller ADE, A's."""
    future = straight()                                      # H = 60 steps
    a = future + torch.tensor([0.0, 1.0])
    a[:, -1] = future[:, -1] + torch.tensor([0.0, 5.0])
    b = future + torch.tensor([0.0, 2.0])
    b[:, -1] = future[:, -1] + torch.tensor([0.0, 0.5])
    c = future + torch.tensor([0.0, 9.0])                     # a third, unlikely mode
    modes = torch.stack([a[0], b[0], c[0]])[None]            # (1, 3, H, 2)
    res = run(modes, (0.5, 0.3, 0.2), future, ks=(2, 3))
    board = res["leaderboard"]["all"]
    ade_a, ade_b = (59 * 1.0 + 5.0) / 60, (59 * 2.0 + 0.5) / 60
    assert board["min_fde_2"] == pytest.approx(0.5) and board["min_ade_2"] == pytest.approx(ade_b, rel=1e-5)
    assert board["nus_min_ade_2"] == pytest.approx(ade_a, rel=1e-5)
    # brier over the top 2 renormalises (0.5, 0.3) to (0.625, 0.375); B is the match
    assert board["brier_min_fde_2"] == pytest.approx(0.5 + (1 - 0.375) ** 2, rel=1e-5)
    assert board["brier_min_fde_3"] == pytest.approx(0.5 + (1 - 0.3) ** 2, rel=1e-5)
    # Argoverse's miss looks at the end only; nuScenes' at every step: B strays 2 m, A 5 m at the end
    assert board["miss_rate_2"] == 0.0 and board["nus_miss_rate_2"] == 0.0     # B stays within 2 m
    tight = run(modes, (0.5, 0.3, 0.2), future, ks=(2,), miss_threshold_m=1.5)["leaderboard"]["all"]
    assert tight["miss_rate_2"] == 0.0 and tight["nus_miss_rate_2"] == 1.0     # B's 2 m lateral offset misses


def test_leaderboard_ties_go_to_the_first_mode():
    future = straight()
    same = torch.cat([future + torch.tensor([0.0, 1.0]), future + torch.tensor([0.0, -1.0])])[None]
    board = run(same, (0.5, 0.5), future, ks=(1,))["leaderboard"]["all"]
    assert board["min_fde_1"] == pytest.approx(1.0) and board["brier_min_fde_1"] == pytest.approx(1.0)


def test_maneuver_slices_and_shares():
    future = straight().expand(4, H, 2)
    offsets = torch.tensor([1.0, 2.0, 3.0, 4.0])
    pred = (future + torch.stack([torch.zeros(4), offsets], -1)[:, None])[:, None]
    m = TrajectoryMetrics(H)
    m.update(pred, torch.zeros(4, 1), future, torch.ones(4, H, dtype=torch.bool), torch.tensor([0, 1, 1, 2]))
    res = m.compute()
    sel = res["errors"]["selected"]
    assert sel["left"]["displacement"]["at_6s"] == pytest.approx(1.0)
    assert sel["straight"]["displacement"]["at_6s"] == pytest.approx(2.5)
    assert sel["right"]["displacement"]["at_6s"] == pytest.approx(4.0)
    assert sel["all"]["displacement"]["at_6s"] == pytest.approx(2.5)
    assert res["slices"]["straight"] == {"samples": 2, "share": 0.5}
    assert res["slices"]["left"]["share"] == 0.25


def test_states_add_up_over_batches():
    g = torch.Generator().manual_seed(0)
    traj, logits = torch.randn(10, 3, H, 2, generator=g) * 5, torch.randn(10, 3, generator=g)
    future = torch.randn(10, H, 2, generator=g).cumsum(1)
    mask = torch.rand(10, H, generator=g) > 0.2
    man = torch.randint(0, 3, (10,), generator=g)
    whole, parts = TrajectoryMetrics(H), TrajectoryMetrics(H)
    whole.update(traj, logits, future, mask, man)
    for s in (slice(0, 3), slice(3, 10)):
        parts.update(traj[s], logits[s], future[s], mask[s], man[s])
    assert _close(whole.compute(), parts.compute())


def _close(a, b):
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_close(a[k], b[k]) for k in a)
    return a == pytest.approx(b, rel=1e-9, abs=1e-12)


def test_mode_calibration_by_hand():
    future = straight()
    modes = torch.cat([future, future + torch.tensor([0.0, 5.0])])[None].expand(4, 2, H, 2)
    # probabilities of the right mode (mode 0) in 4 samples: 0.75, 0.75, 0.25, 0.25
    probs = torch.tensor([[0.75, 0.25], [0.75, 0.25], [0.25, 0.75], [0.25, 0.75]])
    cal = ModeCalibration(DisplacementDistance(), bins=4)
    cal.update(modes, probs.log(), future.expand(4, H, 2), torch.ones(4, H, dtype=torch.bool))
    res = cal.compute()
    assert res["count"] == [0, 4, 0, 4]
    assert res["frequency"][1] == 0.5 and res["frequency"][3] == 0.5   # mode 0 is always the best match
    assert res["confidence"][1] == pytest.approx(0.25) and res["confidence"][3] == pytest.approx(0.75)
    assert res["ece"] == pytest.approx(0.5 * 0.25 + 0.5 * 0.25)
    assert res["frequency"][0] is None


def test_mode_temperature_by_hand():
    """Two modes, logits (0, ln 3): p = 0.75 for mode 1 at T = 1, but mode 1 is the best match in 6 of 10
    samples. The NLL of softmax(logits / T) is -(0.6 ln s + 0.4 ln(1 - s)), s = sigmoid(ln 3 / T), least
    where s = 0.6: T* = ln 3 / ln 1.5 = 2.7095; there the ECE is 0 (bins of 0.4 and 0.6 hit 40 % / 60 %)."""
    future = straight()
    near, far = future, future + torch.tensor([0.0, 5.0])
    hits = [1] * 6 + [0] * 4
    modes = torch.stack([torch.cat([far, near]) if h else torch.cat([near, far]) for h in hits])   # (10, 2, H, 2)
    logits = torch.tensor([[0.0, math.log(3.0)]]).expand(10, 2)
    t_star = math.log(3.0) / math.log(1.5)
    cal = ModeCalibration(DisplacementDistance(), bins=10, temperature_steps=201, temperature_range=(1.0, 4.0))
    cal.update(modes[:4], logits[:4], future.expand(4, H, 2), torch.ones(4, H, dtype=torch.bool))   # two batches
    cal.update(modes[4:], logits[4:], future.expand(6, H, 2), torch.ones(6, H, dtype=torch.bool))
    res = cal.compute()
    assert res["ece"] == pytest.approx(0.5 * 0.15 + 0.5 * 0.15)                  # T = 1: 0.75 vs 0.6, 0.25 vs 0.4
    temp = res["temperature"]
    step = (4.0 / 1.0) ** (1 / 200)
    assert t_star / step <= temp["fitted"] <= t_star * step and not temp["at_edge"]
    g = 57                                                                       # any grid point, by the formula
    s = 1 / (1 + math.exp(-math.log(3.0) / temp["grid"][g]))
    assert temp["nll"][g] == pytest.approx(-(0.6 * math.log(s) + 0.4 * math.log(1 - s)))
    assert temp["ece_at_fitted"] == pytest.approx(0.0, abs=2e-3)
    assert ModeCalibration.summary(res) == {"mode_ece": res["ece"], "mode_temperature": temp["fitted"],
                                            "mode_ece_at_fitted": temp["ece_at_fitted"]}
    cal = ModeCalibration(DisplacementDistance(), bins=10, temperature_steps=9, temperature_range=(0.25, 0.5))
    cal.update(modes, logits, future.expand(10, H, 2), torch.ones(10, H, dtype=torch.bool))
    assert cal.compute()["temperature"]["at_edge"]                               # the optimum lies beyond the grid
    with pytest.raises(ValueError, match="temperature_range 0 < low <= high"):
        ModeCalibration(temperature_steps=5, temperature_range=(0.0, 2.0))
    # lane following: a mode that does not exist takes no probability, and a sample it would match best is not
    # counted in the NLL (else -log 0): the same NLL as the six samples whose best match exists
    valid = torch.tensor([[True, True]] * 6 + [[False, True]] * 4)       # the last four match mode 0 best
    cal = ModeCalibration(DisplacementDistance(), bins=10, temperature_steps=3, temperature_range=(1.0, 4.0))
    cal.update(modes, logits, future.expand(10, H, 2), torch.ones(10, H, dtype=torch.bool), valid)
    six = ModeCalibration(DisplacementDistance(), bins=10, temperature_steps=3, temperature_range=(1.0, 4.0))
    six.update(modes[:6], logits[:6], future.expand(6, H, 2), torch.ones(6, H, dtype=torch.bool))
    assert cal.compute()["temperature"]["nll"] == pytest.approx(six.compute()["temperature"]["nll"])


def test_mode_calibration_uses_the_models_distance():
    # Mode 0 ends 4 deg off the truth but far behind; mode 1 is closer in displacement but 20 deg off.
    future = straight()
    end = future[0, -1]
    a, b = math.radians(4), math.radians(20)
    rot = lambda th: torch.tensor([[math.cos(th), -math.sin(th)], [math.sin(th), math.cos(th)]])
    m0 = (future * 0.5) @ rot(a).T
    m1 = future @ rot(b).T
    modes = torch.stack([m0[0], m1[0]])[None]
    assert torch.linalg.vector_norm(m1[0, -1] - end) < torch.linalg.vector_norm(m0[0, -1] - end)
    probs = torch.tensor([[0.9, 0.1]]).log()
    mask = torch.ones(1, H, dtype=torch.bool)
    angle = ModeCalibration(AngleDistance(5.0), bins=10)
    angle.update(modes, probs, future, mask)
    disp = ModeCalibration(DisplacementDistance(), bins=10)
    disp.update(modes, probs, future, mask)
    assert angle.compute()["frequency"][9] == 1.0 and disp.compute()["frequency"][9] == 0.0


def test_trajectory_maneuver_classes():
    t = torch.linspace(0, math.pi / 2, H)
    left = torch.stack([10 * torch.sin(t), 10 * (1 - torch.cos(t))], -1)   # quarter circle to the left
    right = left * torch.tensor([1.0, -1.0])
    still = torch.zeros(H, 2)
    cls = trajectory_maneuver(torch.stack([left, straight()[0], right, still]))
    assert cls.tolist() == [0, 1, 2, 1]


def test_maneuver_calibration_against_truth():
    t = torch.linspace(0, math.pi / 2, H)
    left = torch.stack([10 * torch.sin(t), 10 * (1 - torch.cos(t))], -1)
    traj = torch.stack([left, straight()[0]])[None].expand(2, 2, H, 2)     # mode 0 turns left
    probs = torch.tensor([[0.3, 0.7], [0.3, 0.7]]).log()
    truth = torch.tensor([[0.25, 0.5, 0.25], [float("nan")] * 3])
    cal = ManeuverCalibration(bins=10)
    cal.update(traj, probs, torch.tensor([0, 1]), truth)
    res = cal.compute()["maneuvers"]
    assert res["left"]["mean_predicted"] == pytest.approx(0.3)
    assert res["left"]["label_share"] == pytest.approx(0.5)
    assert res["left"]["samples_with_truth"] == 1
    assert res["left"]["mae_vs_truth"] == pytest.approx(0.05)
    assert res["straight"]["mae_vs_truth"] == pytest.approx(0.2)
    assert res["right"]["mean_predicted"] == pytest.approx(0.0)
