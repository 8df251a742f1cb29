"""Hand-computed checks of what benchmark scripts compute (the scripts themselves run by hand)."""
import importlib.util
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _script(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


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
    assert "| AV2 | CV | – | 9 | 0.40 | 8.00 |" in text
    run = tmp_path / "run" / ".hydra"
    run.mkdir(parents=True)
    (run / "config.yaml").write_text("data:\n  name: mix\n  sources: {synthetic: {}, av2: {}, waymo: {}}\n  train_on: [synthetic, av2]\n")
    assert s.trained_sources(run.parent) == {"av2"}
    (run / "config.yaml").write_text("data:\n  name: synthetic\n")
    assert s.trained_sources(run.parent) == set()
