"""Hyperparameter search (``hparams_search=mtp_optuna``): a 3-trial Optuna search on the tiny preset
finishes and writes the best overrides; a second launch of the same study continues it (the trial
count grows, no trial is trained twice); the report reads the folder; a missing objective is one line."""
import json
import sqlite3
import subprocess
import sys

import pytest
import yaml

from conftest import ROOT
from mtp.reporting.search import trials


def _search(tmp_path, *extra):
    return subprocess.run(
        [sys.executable, "src/train.py", "hparams_search=mtp_optuna", "debug=tiny", "hydra.sweeper.n_trials=3",
         "trainer.max_steps=2", "trainer.val_check_interval=2", "trainer.limit_val_batches=2", "logger=none",
         f"paths.data_dir={tmp_path}/data", f"hydra.sweep.dir={tmp_path}/search", *extra],
        cwd=ROOT, capture_output=True, text=True, timeout=900)


@pytest.mark.slow
def test_an_optuna_search_finishes_and_a_relaunch_continues_it(tmp_path):
    first = _search(tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    best = yaml.safe_load((tmp_path / "search" / "optimization_results.yaml").read_text())
    assert {"model.optimizer.lr", "loss.alpha", "model.head.hidden.0"} <= set(best["best_params"])
    assert "Best parameters" in first.stderr + first.stdout
    folders = sorted(p.name for p in (tmp_path / "search").glob("trial-*"))
    assert len(folders) == 3
    second = _search(tmp_path)
    assert second.returncode == 0, second.stderr[-3000:]
    db = sqlite3.connect(tmp_path / "search" / "optuna.db")
    (n,), = db.execute("select count(*) from trials").fetchall()
    assert n == 6                                                   # the study grew ...
    after = sorted(p.name for p in (tmp_path / "search").glob("trial-*"))
    assert len(after) == 6 and set(folders) <= set(after)           # ... with 3 new parameter sets
    for folder in after:                                            # each trained once, to its objective
        done = json.loads((tmp_path / "search" / folder / "train_metrics.json").read_text())
        assert done["global_step"] == 2 and done["config"]["optimized_metric"] == "val/at_6s"
    names, objective, rows = trials(tmp_path / "search")
    assert objective == "val/at_6s" and len(rows) == 6 and all(r["value"] is not None for r in rows)
    assert rows[0]["value"] == min(r["value"] for r in rows)
    rep = subprocess.run([sys.executable, "src/report.py", f"{tmp_path}/search", "--search"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300)
    assert rep.returncode == 0, rep.stderr[-2000:]
    assert (tmp_path / "search" / "search.png").stat().st_size > 10_000
    assert (tmp_path / "search" / "search.md").read_text().count("| trial-") == 6


def test_a_storage_that_is_no_database_is_one_line_and_stays_as_it_was(tmp_path):
    """The sweep folder's optuna.db, or a storage named on the command line, that is some other file:
    one line (it was 248 lines and three tracebacks), status 2, the file unchanged."""
    (tmp_path / "search").mkdir()
    notes = tmp_path / "search" / "optuna.db"
    notes.write_text("my notes, not a database\n" * 50)
    for extra in ([], [f"hydra.sweeper.storage=sqlite:///{tmp_path}/search/optuna.db"]):
        r = _search(tmp_path, *extra)
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        assert lines[-1] == (f"error: hydra.sweeper.storage: {notes} exists and is not an SQLite database (mtp will "
                             f"not overwrite it); name another file (hydra.sweeper.storage=sqlite:///...)")
        assert notes.read_text().startswith("my notes")


def test_a_missing_objective_is_one_clear_line():
    from omegaconf import OmegaConf

    from mtp.run.train import objective

    cfg = OmegaConf.create({"optimized_metric": "val/at_7s"})
    with pytest.raises(ValueError, match=r"optimized_metric=val/at_7s: the run logged no such metric \(it has val/ade"):
        objective(cfg, {"metrics": {"val/ade": 1.0, "train/loss": 2.0}})
    assert objective(OmegaConf.create({}), {"metrics": {"val/ade": 1.5}}) == 1.5
