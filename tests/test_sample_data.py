"""Where the real sample data is absent (a clone without ../shared beside it), its tests are skipped
with a line saying where it goes; under MTP_REQUIRE_SAMPLE_DATA=1 (CI) that is a failure instead."""
import os
import subprocess
import sys

from conftest import ROOT

TEST = "tests/test_av2.py::test_reads_every_scenario_with_map"


def _pytest(tmp_path, **env):
    run_env = {k: v for k, v in os.environ.items() if k != "MTP_REQUIRE_SAMPLE_DATA"}
    run_env.update(MTP_SAMPLE_DATA=str(tmp_path / "nowhere"), **env)
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider", TEST], cwd=ROOT,
                          env=run_env, capture_output=True, text=True, timeout=120)


def test_missing_sample_data_is_a_skip_that_says_where_it_goes(tmp_path):
    r = _pytest(tmp_path)
    assert r.returncode == 0, r.stdout[-2000:]
    assert "1 skipped" in r.stdout
    assert f"real sample data av2-forecasting/ not found in {tmp_path / 'nowhere'}" in r.stdout
    assert "set MTP_SAMPLE_DATA" in r.stdout


def test_ci_requires_the_sample_data(tmp_path):
    r = _pytest(tmp_path, MTP_REQUIRE_SAMPLE_DATA="1")
    assert r.returncode == 1 and "1 error" in r.stdout, r.stdout[-2000:]
    assert "real sample data av2-forecasting/ not found" in r.stdout
