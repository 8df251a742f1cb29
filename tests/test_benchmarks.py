"""Hand-computed checks of what the report's tables over real data (``src/report.py <mode>``, ``mtp.reporting``)
and the research scripts (``research/``) compute; the tables' runs themselves are made by hand."""
import argparse
import importlib
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


RESEARCH = ("one_second", "domain_gap", "keyframe_noise", "transfer_diagnosis", "learning_curves", "raster_statistics",
            "layer_ablation", "mode_temperature", "speed_bands", "heading_offset", "layer_dropout_fidelity")
TABLES = {"real_transfer": "transfer", "interaction_table": "interaction", "lolo_table": "lolo",
          "interpret_table": "interpret"}


def _script(name):
    if name in TABLES:
        return importlib.import_module(f"mtp.reporting.{TABLES[name]}")
    where = ROOT / ("research" if name in RESEARCH else "benchmarks") / f"{name}.py"
    return _load(name, where)


def _load(name, where):
    spec = importlib.util.spec_from_file_location(name, where)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _report(mode, *argv):
    """``python src/report.py <mode> <argv>`` in this process."""
    from mtp.commands.report import table_mode

    return table_mode(mode, list(argv))


def test_one_second_scores_by_hand():
    s = _script("one_second")
    true = np.array([[1.0, 0.0], [5.0, 0.0], [10.0, 0.0], [20.0, 0.0]])
    # a predictor that regresses to the mean: half of each true distance plus 4 m, 1 m to the left
    pred = np.stack([0.5 * true[:, 0] + 4.0, np.ones(4)], 1)
    out = s.scores(pred, true)
    assert out["slope"] == pytest.approx(0.5) and out["r"] == pytest.approx(1.0)
    along = np.abs(0.5 * true[:, 0] + 4.0 - true[:, 0])          # 3.5, 1.5, 1, 6
    assert out["along"] == pytest.approx(along.mean()) and out["cross"] == pytest.approx(1.0)
    assert out["at_1s"] == pytest.approx(np.hypot(along, 1.0).mean())
    assert out["0-3"] == pytest.approx(np.hypot(3.5, 1.0)) and out["3-8"] == pytest.approx(np.hypot(1.5, 1.0))
    assert out["8-13"] == pytest.approx(np.hypot(1.0, 1.0)) and out["13-inf"] == pytest.approx(np.hypot(6.0, 1.0))
    assert s.scores(true, true)["at_1s"] == 0.0 and s.scores(true, true)["slope"] == pytest.approx(1.0)


def test_one_second_refuses_a_folder_without_a_run(tmp_path):
    s = _script("one_second")
    with pytest.raises(SystemExit, match="no train_metrics.json"):
        s.run_folder(tmp_path)


def test_real_transfer_table_by_hand(tmp_path):
    """Mean ± sample std over seeds, the CV verdict (@6s below CV and @1s not above, in the mean; per
    seed counted), 'seen in training' for a source a run trained on, and the training sources read
    from a run's config (a mix's train_on, or a single source's name)."""
    s = _script("real_transfer")
    m = lambda a1, a6: {"at_1s": a1, "at_6s": a6, "ade": 1.0, "fde": a6, "min_ade_3": 0.5}  # noqa: E731
    res = {"cpu": "test CPU", "sources": {"av2": {"name": "AV2", "baselines": {
        "UKF": {"metrics": m(0.3, 5.0), "samples": 9}, "CV": {"metrics": m(0.4, 8.0), "samples": 9}},
        "groups": {"ours": [{"metrics": m(0.2, 6.0), "samples": 9, "seen": False},
                            {"metrics": m(0.6, 9.0), "samples": 9, "seen": False},
                            {"metrics": m(0.3, 3.0), "samples": 9, "seen": False}],
                   "mixed": [{"metrics": m(0.1, 1.0), "samples": 9, "seen": True}]}}}}
    text = s.table(res)
    ours = next(line for line in text.splitlines() if "| ours |" in line)
    # @1s 0.2, 0.6, 0.3: mean 0.3667, std 0.2082; @6s 6, 9, 3: mean 6, std 3
    assert "| 0.37 ± 0.21 | 6.00 ± 3.00 |" in ours and ours.endswith("| 0.50 | yes (2/3 seeds) |")
    assert next(line for line in text.splitlines() if "| mixed |" in line).endswith("| seen in training |")
    assert "| AV2 | CV | – | 9 | 0.40 | 8.00 |" in text and "| 8.00 | – | – | – |" in text   # no along / cross
    assert s.along_cross([{"along_ade": 1.0, "cross_ade": 0.2}, {"along_ade": 2.0, "cross_ade": 0.4}]) == "1.50 / 0.30"
    d = s.deltas(res, "ours").splitlines()
    assert d[2] == "| predictor | AV2 |" and d[4] == "| ours (its means) | 0.367 / 6.00 |"
    assert d[5] == "| CV (its errors) | 0.400 / 8.00 |"
    assert d[6] == "| mixed | -0.267 / -5.00 |" and len(d) == 7        # 0.1 - 0.3667, 1 - 6
    run = tmp_path / "run" / ".hydra"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("data:\n  name: mix\n  sources: {synthetic: {}, av2: {}, waymo: {}}\n  train_on: "
                                     "[synthetic, av2]\n")
    assert s.trained_sources(run.parent) == {"synthetic", "av2"}
    (run / "config.yaml").write_text("data:\n  name: nuplan\n")             # not a source of the table
    assert s.trained_sources(run.parent) == set()
    # a fine-tune counts what its init_from checkpoint trained on, read as data, and so on back
    import torch
    first, second = tmp_path / "first.ckpt", tmp_path / "second.ckpt"
    torch.save({"mtp_config": {"data": {"name": "interaction"}}}, first)
    torch.save({"mtp_config": {"data": {"name": "av2"}, "init_from": str(first)}}, second)
    (run / "config.yaml").write_text(f"data:\n  name: synthetic\ninit_from: {second}\npaths:\n  run_dir: "
                                     f"${{hydra:run.dir}}\n")
    assert s.trained_sources(run.parent) == {"synthetic", "av2", "interaction"}
    first.unlink()                                                           # its start is gone: one line
    with pytest.raises(SystemExit, match=r"init_from: .*no checkpoint at"):
        s.trained_sources(run.parent)
    # on a source scored on its test split, a run that trained on it says so
    res["sources"]["interaction"] = {"name": "INTERACTION test", "split": "test",
                                     "baselines": res["sources"]["av2"]["baselines"],
                                     "groups": {"ours": [{"metrics": m(0.2, 4.0), "samples": 9, "seen": True}]}}
    t = s.table(res)
    assert "| INTERACTION test | ours | 1 | 9 |" in t and t.rstrip().endswith("| trained on its train split |")


def test_real_transfer_joins_an_earlier_table(tmp_path):
    """--earlier: an earlier table's groups join this one's per source, a run of the same folder name
    and label replaced by its new evaluation; the header names both machines; a file that is not such
    a table is a one-line error."""
    s = _script("real_transfer")
    row = lambda run, a6: {"run": run, "metrics": {"at_6s": a6}, "samples": 9, "seen": False}  # noqa: E731
    old = {"cpu": "old CPU", "sources": {"av2": {"groups": {
        "INTERACTION": [row("/a/runs/i-seed0", 7.0), row("/a/runs/i-seed1", 7.4)], 
        "built-in": [row("/a/runs/b-seed0", 19.5)]}}}}
    path = tmp_path / "results.json"
    path.write_text(json.dumps(old))
    got = s.load_earlier(path)
    merged = s.merge_groups({"built-in": [row("/b/runs/b-seed0", 18.0)], "fine-tuned": [row("/b/runs/f", 9.0)]},
                            got["sources"]["av2"]["groups"])
    assert list(merged) == ["built-in", "fine-tuned", "INTERACTION"]
    assert [r["metrics"]["at_6s"] for r in merged["built-in"]] == [18.0]                 # the new evaluation
    assert [r["run"] for r in merged["INTERACTION"]] == ["/a/runs/i-seed0", "/a/runs/i-seed1"]
    m = {"at_1s": 0.4, "at_6s": 8.0, "ade": 1.0, "fde": 8.0}
    text = s.table({"cpu": "new CPU", "earlier": [{"path": str(path), "cpu": "old CPU"}], "sources": {"av2": {
        "name": "AV2", "baselines": {"CV": {"metrics": m, "samples": 9}},
        "groups": {"x": [{"metrics": m, "samples": 9, "seen": False}]}}}})
    assert text.startswith(f"Measured on new CPU (the runs of {path}: on old CPU);")
    path.write_text(json.dumps({"all": {}}))
    with pytest.raises(SystemExit, match=r"--earlier .*: not a results.json of this script"):
        s.load_earlier(path)
    path.write_text(json.dumps({"sources": {"av2": {"groups": {"x": [{"run": "r", "metrics": {}}]}}}}))
    with pytest.raises(SystemExit, match=r"av2 / x run 0 lacks samples, seen"):
        s.load_earlier(path)


def test_interaction_goals_by_hand():
    """The goals on real traffic by the paired rule: a baseline's one evaluation stands for every seed;
    ratios judged against their bound by mean ± 2 SE, differences by the findings' rule."""
    s = _script("interaction_table")

    def res(seed, a1, a6):
        return {"config": {"seed": seed}, "results": {"trajectory": {"errors": {"selected": {"all": {
            "displacement": {"at_1s": a1, "at_6s": a6}}}}}}}

    rows = {"MTP-angle M=3": [res(0, 0.22, 4.0), res(1, 0.21, 4.2), res(2, 0.23, 4.4)],
            "state only": [res(0, 0.16, 8.0), res(1, 0.17, 5.0), res(2, 0.16, 8.8)],
            "STP": [res(0, 0.2, 4.1), res(1, 0.2, 4.1)],
            "UKF": [res(0, 0.20, 12.0)], "CV": [res(0, 0.43, 12.4)]}
    seeded = s.per_seed(rows)
    assert [r["config"]["seed"] for r in seeded["UKF"]] == [0, 1, 2] and rows["UKF"][0]["config"]["seed"] == 0
    got = {name: (verdict, detail) for name, verdict, detail in s.goals(seeded)}
    # 4.0/12, 4.2/12, 4.4/12: mean 0.35, SE 0.0167/sqrt(3)... mean + 2 SE = 0.3693 <= 0.4
    assert got["MTP-angle M=3 @6s ≤ 0.4 × UKF"][0] == "met"
    assert "0.350 ± 0.010 (n=3)" in got["MTP-angle M=3 @6s ≤ 0.4 × UKF"][1]
    # UKF - MTP @1s: -0.02, -0.01, -0.03: mean -0.02, SE 0.00577: below -2 SE, the UKF is better
    assert got["MTP-angle M=3 better than UKF at 1 s"][0] == "missed"
    assert got["MTP-angle M=3 better than CV at 1 s"][0] == "met"
    # 4/8, 4.2/5, 4.4/8.8 = 0.5, 0.84, 0.5: mean 0.613, SE 0.113: 0.613 - 0.227 < 0.75 < 0.613 + 0.227
    raster = got["the raster earns its place: raster + state ≥ 25 % better than the state only at 6 s"]
    assert raster[0] == "inconclusive" and "0.613 ± 0.113 (n=3)" in raster[1]
    # STP - MTP @6s over seeds 0, 1: +0.1, -0.1: mean 0, neither
    assert got["multimodality earns its place: M = 3 beats M = 1 (STP) at 6 s"][0] == "inconclusive"
    del seeded["STP"]
    assert s.goals(seeded)[-1][1] == "not measured"
    lines = s.verdict_lines(rows)
    first = next(line for line in lines if line.startswith("- **1. Single-trajectory predictors"))
    # the UKF comparison is paired over all three seeds; STP's over two, and it decides nothing
    assert "— inconclusive" in first and "UKF − MTP-angle M=3 @6s +7.80 ± 0.12 m (n=3)" in first


def test_interaction_table_rebuilds_rows_from_an_earlier_results_json(tmp_path):
    """An earlier table's records (format 2) join new runs: a run of the same name and label is
    replaced, a baseline evaluated now replaces the earlier one, rows keep seed order; a file of the
    older metrics-only format or with an incomplete record is a one-line error."""
    s = _script("interaction_table")

    def rec(run, seed, a6, samples=9):
        res = {"config": {"seed": seed, "lr": 1}, "samples": samples, "model": {}, "metrics": {"at_6s": a6},
               "results": {"trajectory": {"errors": {"selected": {"all": {"displacement": {"at_6s": a6}}}}}}}
        return s.record(run, res)

    assert rec("a", 2, 4.0)["config"] == {"seed": 2}                    # only the seed of the config is kept
    earlier = {"all": {"STP": [rec("stp-seed0", 0, 6.3)], 
                       "MTP-angle M=3": [rec("m-seed1", 1, 4.8), rec("m-seed0", 0, 5.0)],
                       "CV": [rec("baseline-cv", 0, 12.4)]}}
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"format": s.FORMAT, "scopes": earlier}))
    got = s.load_earlier(path)
    assert got == json.loads(json.dumps(earlier))
    now = {"STP": [rec("stp-seed2", 2, 6.0), rec("stp-seed1", 1, 6.1)], "MTP-angle M=3": [rec("m-seed1", 1, 4.7)],
           "CV": [rec("baseline-cv", 0, 12.5)]}
    merged = s.merge(now, got["all"], {"CV"})
    assert [r["run"] for r in merged["STP"]] == ["stp-seed0", "stp-seed1", "stp-seed2"]
    assert [r["metrics"]["at_6s"] for r in merged["MTP-angle M=3"]] == [5.0, 4.7]      # seed 1's new evaluation
    assert merged["CV"] == now["CV"] and list(merged)[-1] == "CV"                     # the baseline of now only
    assert s.merge({}, got["all"], set())["CV"] == got["all"]["CV"]                   # none now: the earlier one
    # the paired goal over the merged seeds: STP − MTP @6s = 1.3, 1.4 (seeds 0, 1) -> better by the rule
    verdicts = {name: v for name, v, _ in s.goals(merged)}
    assert verdicts["multimodality earns its place: M = 3 beats M = 1 (STP) at 6 s"] == "met"
    s.same_test_set("all", merged)
    with pytest.raises(SystemExit, match=r"all: the rows were scored on different test sets .*STP stp-seed9 10"):
        s.same_test_set("all", {**merged, "STP": merged["STP"] + [rec("stp-seed9", 9, 6.0, samples=10)]})
    path.write_text(json.dumps({"all": {"STP": [{"at_6s": 6.3}]}}))                  # the metrics-only format
    with pytest.raises(SystemExit, match=r"--earlier .*results.json: not a results.json of format 2"):
        s.load_earlier(path)
    path.write_text(json.dumps({"format": 2, "scopes": {"all": {"STP": [{"run": "x", "metrics": {}}]}}}))
    with pytest.raises(SystemExit, match=r"all / STP record 0 lacks config, samples, model, results"):
        s.load_earlier(path)
    path.write_text("{")
    with pytest.raises(SystemExit, match=r"not readable as JSON"):
        s.load_earlier(path)


def test_interaction_table_scores_the_locations_in_one_pass(tmp_path, monkeypatch):
    """--per-location: one evaluation with ``evaluation.group_by`` gives every scope; a cached one made
    without the locations is made again, a location with no samples is a one-line error."""
    s = _script("interaction_table")
    calls = []

    def fake(out, *args, ckpt=None, split="all"):
        calls.append(args)
        out.mkdir(parents=True, exist_ok=True)
        if (out / "metrics.json").is_file():
            return json.loads((out / "metrics.json").read_text())
        res = {"samples": 5, "metrics": {"at_6s": 1.0}}
        if any(a.startswith("evaluation.group_by=") for a in args):
            res["group_by"], res["groups"] = "x", {}
            for loc, n in (("A", 2), ("B", 3)):
                (out / "groups" / loc).mkdir(parents=True)
                (out / "groups" / loc / "metrics.json").write_text(json.dumps({"samples": n, "loc": loc}))
                res["groups"][loc] = {"samples": n}
        (out / "metrics.json").write_text(json.dumps(res))
        return res

    monkeypatch.setattr(s, "evaluate", fake)
    out = tmp_path / "run-all"
    assert [scope for scope, _ in s.scored(out, ["baseline=cv"], None, [])] == ["all"]   # cached, no groups
    got = s.scored(out, ["baseline=cv"], None, ["A", "B"])
    assert [(scope, r.get("loc"), r["samples"]) for scope, r in got] == [("all", None, 5), ("A", "A", 2), ("B", "B", 3)]
    assert len(calls) == 3 and calls[-1][-1] == f"evaluation.group_by='{s.LOCATION_OF_SCENE}'"  # made again, grouped
    s.scored(out, ["baseline=cv"], None, ["A"])
    assert len(calls) == 4                                                               # the grouped one reused
    with pytest.raises(SystemExit, match=r"run-all: no test samples of C \(the locations scored: A, B\)"):
        s.scored(out, ["baseline=cv"], None, ["A", "C"])


def test_real_transfer_refuses_unfinished_runs_and_reevaluates_a_new_checkpoint(tmp_path, monkeypatch):
    """A run still training (no complete train_metrics.json) is not evaluated; a cached evaluation is
    reused only for the same checkpoint file."""
    s = _script("real_transfer")
    run = tmp_path / "runs" / "a-seed0"
    (run / "checkpoints").mkdir(parents=True)
    ckpt = run / "checkpoints" / "last.ckpt"
    ckpt.write_bytes(b"epoch 1")
    from mtp.reporting.runs import finished

    assert not finished(run)
    (run / "train_metrics.json").write_text('{"complete": false}')
    assert not finished(run)
    (run / "train_metrics.json").write_text("{not json")
    assert not finished(run)
    (run / "train_metrics.json").write_text('{"complete": true}')
    assert finished(run)
    calls = []

    def fake_eval(out, *args, split="all"):
        calls.append(args)
        out.mkdir(parents=True, exist_ok=True)
        (out / "metrics.json").write_text(json.dumps({"metrics": {"n": len(calls)}}))
        return {"metrics": {"n": len(calls)}}
    monkeypatch.setattr(s, "run_eval", fake_eval)
    cache = tmp_path / "cache" / "av2-a"
    assert s.evaluate(cache, "ckpt_path=x", ckpt=ckpt)["metrics"]["n"] == 1
    assert s.evaluate(cache, "ckpt_path=x", ckpt=ckpt)["metrics"]["n"] == 1        # cached
    ckpt.write_bytes(b"epoch 10, a longer file")                                  # training went on
    assert s.evaluate(cache, "ckpt_path=x", ckpt=ckpt)["metrics"]["n"] == 2
    (run / "train_metrics.json").unlink()
    with pytest.raises(SystemExit, match="has not finished training"):
        _report("transfer", "--group", f"a={tmp_path / 'runs' / '*'}", "--cache", str(tmp_path / "cache"),
                "--out", str(tmp_path / "out"))


def test_domain_gap_motion_statistics_by_hand():
    """Three actors with a full 6-s future (60 steps) and one cut short: speeds 10, 10, 4 m/s, accelerations
    1, -1, 0 m/s²; the first two cover 70 and 40 m, the third 24 m, so CV's along-track residuals are
    +10, -20 and 0 m and a·t²/2 is +18, -18 and 0 m."""
    g = _script("domain_gap")
    T = 60
    t = np.arange(1, T + 1) / 10.0
    dist = np.array([70.0, 40.0, 24.0, 5.0])[:, None] * (t / 6.0)[None]      # uniform along x: only the ends matter
    f = {"state": np.array([[10.0, 1.0, 0.0], [10.0, -1.0, 0.0], [4.0, 0.0, 0.0], [8.0, 0.0, 0.0]], np.float32),
         "future": np.stack([dist, np.zeros_like(dist)], -1), "future_valid": np.ones((4, T), bool),
         "history": np.zeros((4, 10, 2)), "history_valid": np.ones((4, 10), bool),
         "maneuver": np.ones(4, int), "heading_change": np.zeros(4)}
    f["future_valid"][3, 30:] = False                                             # 3 s of future only
    s = g.statistics(f)
    np.testing.assert_allclose(s["_residual"][:3], [10.0, -20.0, 0.0], atol=1e-9)
    assert list(s["_full"]) == [True, True, True, False]
    assert g.carried(s) == pytest.approx((18 * 10 + (-18) * (-20)) / (18 ** 2 * 2))   # 540 / 648 = 0.833
    assert g.slowing(s) == pytest.approx(-5.0)                                    # (10 - 20) / 2: above 6 m/s
    assert g.slowing(s, 0.0, 6.0) == pytest.approx(0.0)
    assert np.isnan(g.slowing(s, 20.0))


def test_domain_gap_heading_off_motion_by_hand():
    """Four actors: one moving straight at 3 deg off its heading (3), one turning through its heading,
    the 0.5 s before t at -2 deg and after at +2 deg (0), one at 2 m/s (too slow: NaN), one with t - 0.5 s
    unobserved (NaN)."""
    g = _script("domain_gap")

    def line(deg, n, sign):                      # (n, 2) positions 1..n steps from t along deg at 10 m/s
        k = np.arange(1, n + 1)[:, None] * 1.0
        return sign * k * np.array([np.cos(np.radians(deg)), np.sin(np.radians(deg))])
    hist = np.stack([line(3, 10, -1)[::-1], line(-2, 10, -1)[::-1], line(0, 10, -1)[::-1], line(0, 10, -1)[::-1]])
    fut = np.stack([line(3, 60, 1), line(2, 60, 1), line(0, 60, 1), line(0, 60, 1)])
    hok, ok = np.ones((4, 10), bool), np.ones((4, 60), bool)
    hok[3, 5] = False                                                            # history[:, -5] is t - 0.5 s
    out = g.off_motion(hist, hok, fut, ok, np.array([10.0, 10.0, 2.0, 10.0]))
    np.testing.assert_allclose(out[:2], [3.0, 0.0], atol=1e-9)
    assert np.isnan(out[2:]).all()


def test_keyframe_noise_statistics_by_hand():
    """White noise of 0.1 m on the 2-Hz keyframes of a constant-velocity track, linearly interpolated:
    lag-1 autocorrelation of the keyframe acceleration -4/6, lag-2 +1/6, std sqrt(96) * 0.1 m; a
    smoothly varying speed without noise: lag-1 near 1; a stray phase (the keyframes) is found."""
    from mtp.data.sources.traffic import annotate_keyframes

    k = _script("keyframe_noise")
    T = 4001
    truth = np.zeros((1, T, 3))
    truth[0, :, 0] = 10.0 * np.arange(T) * 0.1
    pos, _, _ = annotate_keyframes(truth, np.random.default_rng(0), 0.1, every=5, pos_noise_m=0.1)
    a = k.keyframe_accelerations(pos[0, 2:])                                # keyframes at phase 3, not 0
    assert k.autocorrelation(a, 1) == pytest.approx(-4 / 6, abs=0.05)
    assert k.autocorrelation(a, 2) == pytest.approx(1 / 6, abs=0.05)
    assert a.std() == pytest.approx(np.sqrt(96) * 0.1, rel=0.08)
    t = np.arange(600) * 0.1
    smooth = np.stack([10 * t + 3 * np.sin(t / 4), np.zeros_like(t)], 1)     # speed 10 + 0.75 cos(t / 4)
    assert k.autocorrelation(k.keyframe_accelerations(smooth), 1) > 0.9
    assert len(k.keyframe_accelerations(smooth[:10])) == 0 and np.isnan(k.autocorrelation(np.ones(3), 1))
    # every one annotated: 5 mm by chance only
    assert k.interpolated_share(k.keyframes(pos[0, 2:])) < 0.01
    line = np.stack([np.arange(6) * 5.0, np.zeros(6)], 1)                      # 6 keyframes, 4 inner
    line[2, 1] = 0.2                                                           # keyframe 2 annotated off the line
    assert k.interpolated_share(line) == pytest.approx(1 / 4)                 # 1, 2, 3 off their midpoints; 4 on
    assert np.isnan(k.interpolated_share(line[:2]))
    # A speed of 10 m/s then 12: the slope ahead at the jump (step 5) is 12, behind 10.
    x = np.concatenate([np.arange(6) * 1.0, 5.0 + np.arange(1, 6) * 1.2])   # (11,) positions every 0.1 s
    track = np.stack([x, np.zeros_like(x)], 1)
    ahead_speed = np.r_[np.full(5, 10.0), np.full(6, 12.0)]                # step 5 already 12 (ScenarioNet)
    assert k.speed_slopes(track, ahead_speed) == (1, 1, 0)
    assert k.speed_slopes(track, np.r_[np.full(6, 10.0), np.full(5, 12.0)]) == (1, 0, 1)


def test_heading_offset_by_hand():
    """A vehicle driving along +x at 10 m/s with its heading 3 degrees off, then 3 degrees the other way: every
    step's offset +-3 (std 3, median |.| 3); a pedestrian and the steps below the speed are left out; a heading that
    alternates +-1 degree step by step is 8/9 degree off its 9-step mean."""
    from mtp.data.scene import Scene, Tracks, VectorMap

    h = _script("heading_offset")
    T = 40
    pos = np.zeros((3, T, 2))
    pos[:, :, 0] = np.arange(T) * 1.0                                   # 10 m/s at 10 Hz
    pos[1, 20:, 0] = pos[1, 19, 0] + np.arange(T - 20) * 0.2            # 2 m/s from step 20: left out there
    heading = np.radians(np.r_[np.full(20, 3.0), np.full(T - 20, -3.0)])[None].repeat(3, 0)
    heading[2] = np.radians(np.where(np.arange(T) % 2, 1.0, -1.0))
    tracks = Tracks(ids=["a", "b", "c"], object_type=["vehicle", "vehicle", "pedestrian"], position=pos,
                    heading=heading, valid=np.ones((3, T), bool), size=np.ones((3, 2)), category=np.zeros(3, int))
    scene = Scene(id="s", source="test", dt=0.1, tracks=tracks, map=VectorMap({}, [], []))
    off, jitter = h.heading_offsets([scene])
    assert len(off) == (T - 1) + 19 and np.allclose(np.abs(off), 3.0)  # b's steps from 19 on are at 2 m/s
    assert h._row("x", off, jitter).split(" | ")[2:4] == ["3.00", "3.00"] and len(jitter) > 0
    tracks.object_type[2] = "vehicle"
    off, jitter = h.heading_offsets([scene])
    assert np.abs(off[-(T - 1):]) == pytest.approx(np.ones(T - 1))
    assert jitter[-(T - 9):].std() == pytest.approx(8 / 9, rel=0.02)     # +-1 about a 9-step mean of -+1/9


def test_layer_dropout_fidelity_by_hand():
    """One vehicle on a 40 m wide road, a crosswalk of 10 x 20 m ahead of it with half its area off the road:
    half the crosswalk's pixels come back right (the road's colour); the drivable area and the target's box all."""
    from mtp.data.raster import RasterConfig
    from mtp.data.scene import Scene, Tracks, VectorMap

    f = _script("layer_dropout_fidelity")
    T = 80                                                              # 1 s of history and 6 s of future, one sample
    pos = np.zeros((1, T, 2))
    pos[0, :, 0] = np.arange(T) * 0.5                                   # 5 m/s along +x
    tracks = Tracks(ids=["a"], object_type=["vehicle"], position=pos, heading=np.zeros((1, T)),
                    valid=np.ones((1, T), bool), size=np.array([[4.0, 2.0]]), category=np.zeros(1, int))
    road = np.array([[-100.0, -20.0], [100.0, -20.0], [100.0, 20.0], [-100.0, 20.0]])
    crossing = np.array([[25.0, 10.0], [35.0, 10.0], [35.0, 30.0], [25.0, 30.0]])     # y 10..30: half off the road
    scene = Scene(id="s", source="test", dt=0.1, tracks=tracks, map=VectorMap({}, [road], [crossing]))
    got = f.fidelity([scene], RasterConfig(size=128, resolution=0.46875), samples=2)
    n, right = got["crosswalks"]
    assert n > 500 and right / n == pytest.approx(0.5, abs=0.05)
    assert got["drivable"][0] > 10_000 and got["drivable"][0] == got["drivable"][1]
    assert got["target"][0] > 0 and got["target"][0] == got["target"][1]      # the actor's box lies on the road
    assert got["lanes"] == (0, 0) and got["actors"] == (0, 0)


def test_transfer_diagnosis_fit_by_hand():
    """Two actors at 10 m/s over 6 s: one at a = +1 (a·t²/2 = 18 m) the model puts 9 m past CV, one at
    a = -1 it puts 9 m short: slope 0.5, intercept 0; the truths at 62 and 58 m: slope 2/18, intercept 0."""
    d = _script("transfer_diagnosis")
    rows = np.array([[10.0, 1.0, 0.0, 62.0, 0.0, 69.0, 0.0, 6.0],
                     [10.0, -1.0, 0.0, 58.0, 0.0, 51.0, 0.0, 6.0]])
    out = d.diagnose(rows)
    assert out["model"]["slope"] == pytest.approx(0.5) and out["model"]["intercept"] == pytest.approx(0.0, abs=1e-9)
    assert out["truth"]["slope"] == pytest.approx(2 / 18) and out["truth"]["intercept"] == pytest.approx(0.0, abs=1e-9)
    assert out["model_fde"] == pytest.approx(7.0) and out["cv_fde"] == pytest.approx(2.0)
    assert out["loss_vs_cv"] == pytest.approx([5.0, 5.0])
    slope, intercept = d.fit(np.zeros(3), np.array([1.0, 2.0, 3.0]))       # no spread in a: only the mean
    assert np.isnan(slope) and intercept == pytest.approx(2.0)

    # The 1-s breakdown: three samples at 10 m/s (CV at x = 10 after 1 s), two scenes, two checkpoints.
    rows = np.zeros((3, 12))
    rows[:, 0] = 10.0
    rows[:, 1] = [0.1, 3.0, -3.0]                               # |a| bins: < 0.25, >= 2, >= 2
    rows[:, 2] = [0.0, 0.3, 0.0]                                # |heading rate| bins: < 0.02, >= 0.2, < 0.02
    rows[:, 8:10] = [[10.0, 0.0], [10.3, 0.4], [9.0, 0.0]]      # truth at 1 s: CV errors 0, 0.5, 1.0
    model = np.array([[0.2, 0.1, 1.5], [0.4, 0.3, 0.5]])        # two checkpoints' 1-s errors; mean 0.3, 0.2, 1.0
    out = d.one_second(rows, np.array(["a", "b", "b"]), model)
    assert out["scenes"]["a"] == {"samples": 1, "cv": pytest.approx(0.0), "model": pytest.approx([0.2, 0.4])}
    assert out["scenes"]["b"]["cv"] == pytest.approx(0.75) and out["scenes"]["b"]["model"] == pytest.approx([0.8, 0.4])
    acc = {b["bin"]: b for b in out["bins"]["|acceleration| (m/s²)"]}
    assert acc["< 0.25"]["samples"] == 1 and acc["< 0.25"]["loss_sum"] == pytest.approx(0.3)
    assert acc["≥ 2"]["samples"] == 2 and acc["≥ 2"]["loss_sum"] == pytest.approx((0.2 - 0.5) + (1.0 - 1.0))
    assert acc["0.5–1"]["samples"] == 0 and np.isnan(acc["0.5–1"]["cv"])
    rate = {b["bin"]: b for b in out["bins"]["|heading rate| (rad/s)"]}
    assert rate["≥ 0.2"]["model"] == pytest.approx(0.2) and rate["< 0.02"]["cv"] == pytest.approx(0.5)
    assert sum(b["samples"] for b in out["bins"]["speed (m/s)"]) == 3


def _metrics_csv(run: Path, rows: list[dict]) -> None:
    """A CSV logger's metrics.csv: train/loss rows and validation rows, blanks where a row lacks a column."""
    import csv

    run.mkdir(parents=True)
    cols = ["epoch", "step", "train/loss", "val/at_6s", "val/loss"]
    with (run / "metrics.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, cols)
        w.writeheader()
        w.writerows({c: r.get(c, "") for c in cols} for r in rows)


def test_commands_in_the_docs_name_no_machine_path():
    from mtp.reporting.runs import portable_arg, portable_group
    assert portable_group("MTP-angle M=3=/data/me/runs/x-seed[012]") == "MTP-angle M=3=<runs>/x-seed[012]"
    assert portable_group("M=3=outputs/x-seed*") == "M=3=outputs/x-seed*"              # relative: as typed
    assert portable_arg("data.root=/data/interaction") == "data.root=<dir>"
    assert portable_arg("split=all") == "split=all" and portable_arg("--per-location") == "--per-location"


def test_learning_curves_by_hand(tmp_path, monkeypatch, capsys):
    s = _script("learning_curves")
    # two runs of 2 epochs of 100 steps; train/loss every 25 steps; a third still in its first epoch
    a = [{"epoch": 0, "step": k, "train/loss": 4.0 - k / 100} for k in (24, 49, 74, 99)] + \
        [{"epoch": 0, "step": 99, "val/at_6s": 6.0, "val/loss": 3.5}] + \
        [{"epoch": 1, "step": k, "train/loss": 3.0 - (k - 100) / 100} for k in (124, 149, 174, 199)] + \
        [{"epoch": 1, "step": 199, "val/at_6s": 5.0, "val/loss": 2.5}]
    b = [{**r, "val/at_6s": r["val/at_6s"] + 1.0} if "val/at_6s" in r else r for r in a]
    _metrics_csv(tmp_path / "run-a", a)
    _metrics_csv(tmp_path / "run-b", b)
    curve = s.read_curve(tmp_path / "run-a", "val/at_6s", tail=50)
    # the tail before step 99: steps 74 and 99 (49 is not within 50 steps), losses 3.26 and 3.01
    assert [v["train_tail"] for v in curve["val"]] == pytest.approx([(3.26 + 3.01) / 2, (2.26 + 2.01) / 2])
    rows = s.summarize([curve, s.read_curve(tmp_path / "run-b", "val/at_6s", tail=50)], "val/at_6s")
    assert [r["epoch"] for r in rows] == [0, 1] and [r["runs"] for r in rows] == [2, 2]
    assert rows[0]["metric"] == pytest.approx((6.5, 2 ** -0.5)) and rows[0]["change"] is None
    assert rows[1]["metric"][0] == pytest.approx(5.5) and rows[1]["change"] == pytest.approx(-1.0)
    assert rows[1]["gap"][0] == pytest.approx(2.5 - 2.135) and rows[1]["gap"][1] == pytest.approx(0.0)
    # the script: two --group of one label are one group; a run that has not validated is an error naming it
    out = tmp_path / "out"
    monkeypatch.setattr(sys, "argv", ["learning_curves.py", "--group", f"M=3={tmp_path}/run-a", "--group",
                                      f"M=3={tmp_path}/run-b", "--tail", "50", "--out", str(out)])
    s.main()
    page = (out / "curves.md").read_text()
    assert "| M=3 | 1 | 2 | 5.500 ± 0.707 | -1.000 |" in page and (out / "curves.png").stat().st_size > 1000
    assert '--group "M=3=<runs>/run-a"' in page and str(tmp_path) not in page     # the docs name no machine path
    _metrics_csv(tmp_path / "run-c", a[:2])
    monkeypatch.setattr(sys, "argv", ["learning_curves.py", "--group", f"x={tmp_path}/run-*", "--out", str(out)])
    with pytest.raises(SystemExit, match="run-c: no validation logged yet"):
        s.main()
    monkeypatch.setattr(sys, "argv", ["learning_curves.py", "--group", f"x={tmp_path}/run-a", "--metric", "val/ade"])
    with pytest.raises(SystemExit, match="no column val/ade"):
        s.main()


def _eval_folder(path: Path, groups: dict, **top) -> None:
    """A metrics.json with per-group ``at_6s`` / ``mode_ece`` and sample counts: {group: (samples, at_6s, ece)}."""
    path.mkdir(parents=True)
    out = {"samples": sum(n for n, _, _ in groups.values()), "metrics": top,
           "groups": {g: {"samples": n, "metrics": {"at_6s": e, "mode_ece": c}} for g, (n, e, c) in groups.items()}}
    (path / "metrics.json").write_text(json.dumps(out))


def test_lolo_table_by_hand(tmp_path, capsys):
    sweep = tmp_path / "lolo"
    for seed, new in ((0, 6.0), (1, 8.0)):     # the left-out place: 6 and 8 m; the two it saw: 4 m on 100, 7 m on 50
        _eval_folder(sweep / f"mtp-seed{seed}" / "A",
                     {"A": (30, new, 0.1), "B": (100, 4.0, 0.01), "C": (50, 7.0, 0.02)})
    _eval_folder(sweep / "cv-seed0" / "A", {"A": (30, 10.0, None), "B": (100, 9.0, None), "C": (50, 9.0, None)})
    _report("lolo", str(sweep), "--out", str(tmp_path / "out"))
    row = [r for r in (tmp_path / "out" / "table.md").read_text().splitlines() if r.startswith("| A ")][0]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[1:4] == ["30", "2", "7.00 ± 1.41"] and cells[4] == "10.00" and cells[5] == "—"
    assert cells[6] == "0.70 ± 0.14" and cells[8] == "0.100 ± 0.000"
    assert cells[9:12] == ["—", "—", "—"]                     # no temperature grid in these runs
    assert cells[12] == "5.00 ± 0.00"                         # (100 * 4 + 50 * 7) / 150
    with pytest.raises(SystemExit, match="no mtp-seed"):
        _report("lolo", str(tmp_path / "empty"), "--out", str(tmp_path / "o2"))


def test_lolo_arm_against_the_plain_runs_paired_by_seed(tmp_path):
    """A lever's arm (mirror-seed<k>/) against the preset's (mtp-seed<k>/): seed 0 6 vs 8 m, seed 1 7 vs 7 m on the
    new place -> ratios 0.75 and 1.00; ECE 0.05 vs 0.10 and 0.08 vs 0.10 -> −0.05 and −0.02. A seed without a plain
    run is not paired."""
    sweep = tmp_path / "lolo"
    for seed, (mine, plain) in enumerate([((6.0, 0.05), (8.0, 0.10)), ((7.0, 0.08), (7.0, 0.10)), ((5.0, 0.1), None)]):
        _eval_folder(sweep / f"mirror-seed{seed}" / "A", {"A": (30, *mine), "B": (100, 4.0, 0.01)})
        if plain:
            _eval_folder(sweep / f"mtp-seed{seed}" / "A", {"A": (30, *plain), "B": (100, 4.0, 0.01)})
    _report("lolo", str(sweep), "--arm", "mirror", "--against", "mtp", "--out", str(tmp_path / "out"))
    text = (tmp_path / "out" / "table.md").read_text()
    row = [r for r in text.splitlines() if r.startswith("| A ")][0]
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2] == "3 (2 paired)" and cells[-3:] == ["0.88 ± 0.18", "1.00 ± 0.00", "-0.035 ± 0.021"]
    assert "--arm mirror --against mtp" in text and "@6s there / mtp's" in text
    # pooled: the geometric mean of 0.75 and 1.00 is 0.87; one of two pairs better; ECE -0.035 on average
    assert ("2 pairs over 1 left-out places (geometric means of the @6s ratios): **0.87x where it never trained** "
            "(better in 1 of 2), 1.00x on the places it saw (better in 0); mode ECE there -0.035 on average") in text
    # without --out an arm's table goes beside the preset's, not over it
    from mtp.reporting.lolo import add_arguments, out_dir

    parser = argparse.ArgumentParser()
    add_arguments(parser)
    assert out_dir(parser.parse_args([str(sweep), "--arm", "mirror"])) == Path("docs/results/lolo/mirror")
    assert out_dir(parser.parse_args([str(sweep)])) == Path("docs/results/lolo")
    with pytest.raises(SystemExit, match="no nope-seed<k>/ folder .*arm=nope"):
        _report("lolo", str(sweep), "--arm", "nope", "--out", str(tmp_path / "o2"))


def test_lolo_temperature_from_the_other_left_out_places(tmp_path):
    """Three left-out places of one seed fitted T = 1, 2, 4 on themselves; each is scored at the median of the
    other two (A: 3 -> its grid's nearest point 2.83; B: 2.5 -> 2.83 too (nearer than 2 in log); C: 1.5 -> 1.41)."""
    sweep = tmp_path / "lolo"
    grid = [2 ** (k / 2) for k in range(-2, 5)]               # 0.5 … 4, 2^(1/2) apart
    for loc, fitted in (("A", 1.0), ("B", 2.0), ("C", 4.0)):
        run = sweep / "mtp-seed0" / loc
        _eval_folder(run, {loc: (10, 5.0, 0.2), "Z": (10, 4.0, 0.01)})
        m = json.loads((run / "metrics.json").read_text())
        m["groups"][loc]["metrics"]["mode_temperature"] = fitted
        (run / "metrics.json").write_text(json.dumps(m))
        ece = [round(0.01 * (i + 1) + (0.1 if loc == "B" else 0.0), 4) for i in range(len(grid))]   # a mark per point
        (run / "groups" / loc).mkdir(parents=True)
        (run / "groups" / loc / "metrics.json").write_text(json.dumps(
            {"results": {"mode_calibration": {"temperature": {"grid": grid, "ece": ece, "fitted": fitted}}}}))
    _report("lolo", str(sweep), "--out", str(tmp_path / "out"))
    rows = {r.split("|")[1].strip(): [c.strip() for c in r.strip("|").split("|")]
            for r in (tmp_path / "out" / "table.md").read_text().splitlines() if r.startswith("| ") and "|---" not in r}
    assert rows["A"][9:12] == ["1.00", "3.00", "0.060"]         # 2.83 is grid point 5 (0.01 * 6)
    assert rows["B"][9:12] == ["2.00", "2.50", "0.160"]         # 2.5 is nearer 2.83 than 2 in log: point 5 (0.06 + 0.1)
    assert rows["C"][9:12] == ["4.00", "1.50", "0.040"]         # 1.41 is point 3
    rec = json.loads((tmp_path / "out" / "results.json").read_text())
    assert rec["A"]["temperature_from_the_others"] == [{"t": 3.0, "ece": 0.06}]


def _calibrated(path: Path, samples: int, fitted: float, groups: dict | None = None) -> None:
    """An evaluation folder whose mode_calibration has a 5-point grid 0.5 … 2 (NLL least at ``fitted``)."""
    grid = [0.5, 0.7071, 1.0, 1.4142, 2.0]
    k = grid.index(fitted)
    nll = [1.0 + 0.1 * abs(i - k) for i in range(5)]
    ece = [0.05 + 0.01 * abs(i - k) for i in range(5)]
    path.mkdir(parents=True)
    temp = {"grid": grid, "nll": nll, "ece": ece, "fitted": fitted, "nll_at_fitted": nll[k], "ece_at_fitted": ece[k],
            "at_edge": k in (0, 4)}
    cal = {"ece": ece[2], "temperature": temp}
    (path / "metrics.json").write_text(json.dumps({"samples": samples, "metrics": {"at_6s": 4.0},
                                                   "results": {"mode_calibration": cal}}))
    for name, (n, t) in (groups or {}).items():
        _calibrated(path / "groups" / name, n, t)


def test_mode_temperature_table_by_hand(tmp_path, monkeypatch):
    s = _script("mode_temperature")
    _calibrated(tmp_path / "a-seed0", 100, 1.0, {"L1": (60, 1.0), "L2": (40, 0.7071)})
    _calibrated(tmp_path / "a-seed1", 100, 1.4142, {"L1": (60, 1.4142), "L2": (40, 0.7071)})
    _calibrated(tmp_path / "b-seed0", 9, 2.0)
    out = tmp_path / "out"
    monkeypatch.setattr(sys, "argv", ["mode_temperature.py", "--group", f"in={tmp_path}/a-seed*", "--group",
                                      f"shifted={tmp_path}/b-seed*", "--per-group", "--out", str(out)])
    s.main()
    rows = {r.split("|")[1].strip(): [c.strip() for c in r.strip("|").split("|")]
            for r in (out / "table.md").read_text().splitlines() if r.startswith("| ") and "---" not in r}
    # seed 0 fitted T = 1 (ECE at T = 1: 0.05), seed 1 T = 1.41 (ECE at T = 1 one step off: 0.06; NLL 1.1)
    assert rows["in"][1:] == ["2", "100", "4.00 ± 0.00", "0.055 ± 0.007", "1.21 ± 0.29", "1.050 ± 0.071",
                              "1.000 ± 0.000", "0.050 ± 0.000"]
    assert rows["… L2"][5] == "0.71 ± 0.00" and rows["… L1"][2] == "60"
    assert rows["shifted"][5] == "2.00 (1 at the grid's edge)" and rows["shifted"][4] == "0.070"
    assert '--group "in=<runs>/a-seed*"' in (out / "table.md").read_text()
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "metrics.json").write_text(json.dumps({"samples": 1, "metrics": {},
                                                             "results": {"mode_calibration": {"ece": 0.1}}}))
    monkeypatch.setattr(sys, "argv", ["mode_temperature.py", "--group", f"x={tmp_path}/c", "--out", str(out)])
    with pytest.raises(SystemExit, match="has no temperature grid"):
        s.main()


def test_speed_bands_by_hand(tmp_path, monkeypatch):
    """Two evaluations of 4 samples: 2 slow (1 m/s: model 2 and 4 m, CV 8 m), 2 fast (15 m/s: model 10 / 14 m against
    CV 4 m, then 12 / 16 m): slow model 3.00 ± 0.00, ratio 0.38; fast model 12.00 and 14.00 -> 13.00 ± 1.41, CV 4.00,
    ratios 3.0 and 3.5 -> 3.25 ± 0.35. A folder without samples.parquet is not an evaluation."""
    import numpy as np

    from mtp.evaluation.records import speed_band, write_parquet
    s = _script("speed_bands")
    speed = np.array([1.0, 1.0, 15.0, 15.0], dtype=np.float32)
    for k, fast in enumerate(([10.0, 14.0], [12.0, 16.0])):
        (tmp_path / f"e{k}").mkdir()
        err, cv = np.array([2.0, 4.0, *fast], dtype=np.float32), np.array([8.0, 8.0, 4.0, 4.0], dtype=np.float32)
        write_parquet({"speed": speed, "speed_band": speed_band(speed), "err_end": err, "cv_fde": cv},
                      tmp_path / f"e{k}" / "samples.parquet")
    out = tmp_path / "out"
    monkeypatch.setattr(sys, "argv", ["speed_bands.py", "--group", f"src={tmp_path}/e*", "--out", str(out)])
    s.main()
    rows = [[c.strip() for c in r.strip("|").split("|")] for r in (out / "table.md").read_text().splitlines()
            if r.startswith("| src ")]
    assert rows == [["src", "<3 m/s", "2", "50%", "3.00 ± 0.00", "8.00", "0.38 ± 0.00"],
                    ["src", "≥13 m/s", "2", "50%", "13.00 ± 1.41", "4.00", "3.25 ± 0.35"]]
    monkeypatch.setattr(sys, "argv", ["speed_bands.py", "--group", f"x={tmp_path}/out", "--out", str(out)])
    with pytest.raises(SystemExit, match="expected LABEL=GLOB matching run folders with samples.parquet"):
        s.main()


def test_interpret_table_by_hand(tmp_path):
    runs = tmp_path / "runs"
    for seed, fde in ((0, 0.8), (1, 1.0)):
        d = runs / f"interpret-seed{seed}"
        d.mkdir(parents=True)
        m = {"interpret_min_ade_6": 0.3, "interpret_min_fde_6": fde, "interpret_miss_rate_6": 0.15, "at_3s": 1.4}
        (d / "metrics.json").write_text(json.dumps({"samples": 10, "metrics": m, "results": {"interpret": {}},
                                                    "model": {}, "config": {"seed": seed},
                                                    "groups": {"L": {"samples": 10, "metrics": m}}}))
    _report("interpret", "--group", f"MTP={runs}/interpret-seed*", "--out", str(tmp_path / "out"))
    text = (tmp_path / "out" / "table.md").read_text()
    assert "| MTP (n=2) | 0.300 ± 0.000 | 0.900 ± 0.141 | 0.150 ± 0.000 |" in text
    assert "<runs>/interpret-seed*" in text and str(runs) not in text
    assert "TNT (Zhao et al., CoRL 2020)" in text


def test_run_groups_one_parser_for_every_table(tmp_path):
    """``--group LABEL=GLOB``: the glob after the last "=", a label given twice one group, runs sorted; a spec
    without "=", a glob with no run (or none holding ``need``) and an unfinished run are one-line errors."""
    from mtp.reporting.runs import run_groups

    for name in ("x-seed1", "x-seed0", "y-seed0"):
        (tmp_path / name).mkdir()
    (tmp_path / "x-seed0" / "metrics.json").write_text("{}")
    got = run_groups([f"MTP-angle M=3={tmp_path}/x-seed*", f"MTP-angle M=3={tmp_path}/y-*"])
    assert got == [("MTP-angle M=3", [tmp_path / "x-seed0", tmp_path / "x-seed1", tmp_path / "y-seed0"])]
    assert run_groups([f"a={tmp_path}/*"], need="metrics.json") == [("a", [tmp_path / "x-seed0"])]
    for bad in (str(tmp_path), f"a={tmp_path}/none-*", f"={tmp_path}/x-*"):
        with pytest.raises(SystemExit, match="expected LABEL=GLOB"):
            run_groups([bad])
    with pytest.raises(SystemExit, match="x-seed0, .*x-seed1 has not finished training"):
        run_groups([f"a={tmp_path}/x-*"], trained=True)


def test_raster_statistics_layer_shares_by_hand():
    """research/raster_statistics.py: a 4×4 raster with 2 drivable, 1 crosswalk, 3 lane pixels (one along the
    actor's heading, one against, one crossing), 2 amber actor pixels (one at half brightness: fading history),
    the white target and black: the shares of each layer and of the lane directions."""
    from mtp.data.raster import ACTOR_RGB, CROSSWALK_RGB, DRIVABLE_RGB, LANE_HUE_BINS, lane_palette

    s = _script("raster_statistics")
    pal = lane_palette()
    img = np.zeros((4, 4, 3), np.uint8)
    img[0, 0] = img[0, 1] = DRIVABLE_RGB
    img[0, 2] = CROSSWALK_RGB
    img[1, 0] = pal[LANE_HUE_BINS // 2]          # relative direction ~0: along
    img[1, 1] = pal[0]                           # ~ -pi: against
    img[1, 2] = pal[LANE_HUE_BINS // 4]          # ~ -pi/2: crossing
    img[2, 0] = ACTOR_RGB
    img[2, 1] = (ACTOR_RGB[0] // 2, ACTOR_RGB[1] // 2, 0)
    img[3, 3] = (255, 255, 255)
    out = s.layer_shares(img.transpose(2, 0, 1)[None])
    assert out["drivable"][0] == 2 / 16 and out["crosswalk"][0] == 1 / 16 and out["lane"][0] == 3 / 16
    assert out["actors"][0] == 2 / 16 and out["actor_pixels"][0] == 2
    assert out["along"][0] == out["against"][0] == pytest.approx(1 / 3) and out["crossing"][0] == pytest.approx(1 / 3)
    empty = s.layer_shares(np.zeros((1, 3, 4, 4), np.uint8))
    assert np.isnan(empty["along"][0]) and empty["lane"][0] == 0


def test_layer_ablation_table_by_hand():
    """research/layer_ablation.py: two runs, full @6s 4 and 5 m, without lanes 6 and 5 m: mean 5.5 ± 0.707, the
    ratio the mean of each run's own (1.5 and 1.0 -> 1.25), not 5.5 / 4.5; a run without its full row gives no
    ratio; a bad --on is one line."""
    s = _script("layer_ablation")
    recs = [{"run": "s0", "on": "ia", "ablation": "full", "at_6s": 4.0, "mode_ece": 0.01, "samples": 10},
            {"run": "s1", "on": "ia", "ablation": "full", "at_6s": 5.0, "mode_ece": 0.03, "samples": 10},
            {"run": "s0", "on": "ia", "ablation": "lanes", "at_6s": 6.0, "mode_ece": 0.05, "samples": 10},
            {"run": "s1", "on": "ia", "ablation": "lanes", "at_6s": 5.0, "mode_ece": 0.07, "samples": 10},
            {"run": "s2", "on": "av2", "ablation": "actors", "at_6s": 3.0, "mode_ece": None, "samples": 9}]
    table, summary = s.ablation_table(recs, ["lanes", "actors"])
    lanes = summary["ia"]["lanes"]
    assert lanes["at_6s"] == 5.5 and lanes["at_6s_std"] == pytest.approx(0.7071, abs=1e-4)
    assert lanes["ratio"] == pytest.approx(1.25) and lanes["mode_ece"] == pytest.approx(0.06)
    assert summary["ia"]["full"]["ratio"] == 1.0 and summary["av2"]["actors"]["ratio"] is None
    recs[2]["at_1s"], recs[3]["at_1s"] = 0.5, 0.7          # @1s, where the evaluation has it: their mean
    table, summary = s.ablation_table(recs, ["lanes", "actors"])
    assert summary["ia"]["lanes"]["at_1s"] == pytest.approx(0.6) and summary["ia"]["full"]["at_1s"] is None
    assert "| ia | lanes | 2 | 10 | 0.60 | 5.50 ± 0.71 | 1.25 | 0.060 |" in table
    assert "| av2 | actors | 1 | 9 | – | 3.00 | – | – |" in table
    # state fields and joined ablations are names --ablate takes; anything else is refused naming it
    assert s.ablation_name("state.acceleration+state.heading_rate") == "state.acceleration+state.heading_rate"
    with pytest.raises(argparse.ArgumentTypeError, match="state.speed: not a raster layer or state field"):
        s.ablation_name("lanes+state.speed")
    assert s.parse_on("av2=data=av2 split=all") == ("av2", ["data=av2", "split=all"])
    with pytest.raises(SystemExit, match="expected NAME="):
        s.parse_on("data=")
