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
