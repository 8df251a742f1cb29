"""report.py on a tiny sweep: tables with the paper's numbers beside ours, LaTeX, figures."""
import json

import pytest
from conftest import DEBUG_CLI, cli

ROWS = "ukf,stp,mtp_angle-2,mtp_angle-3,mtp_angle-4,me-2"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep")
    r = cli("train.py", "-cd", "sweeps", "-cn", "table1_cpu", *DEBUG_CLI, f"method={ROWS}", "trainer.max_steps=2",
            "trainer.max_epochs=1", "trainer.limit_val_batches=1", "data.loader.num_workers=0",
            f"paths.output_dir={out}", f"paths.data_dir={out}/data", timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return out / "sweeps" / "table1_cpu"


@pytest.mark.slow
def test_report_tables_and_figures(sweep, tmp_path):
    r = cli("report.py", str(sweep), "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr[-3000:]
    md = (tmp_path / "report.md").read_text()
    table1 = md.split("## Table I")[1].split("## Table II")[0]
    rows = [line.split("|")[1].strip() for line in table1.splitlines() if line.startswith("| ")][1:]
    assert rows == ["UKF", "STP", "ME M=2", "MTP-angle M=2", "MTP-angle M=3", "MTP-angle M=4"]  # the paper's order
    ukf = next(line for line in table1.splitlines() if line.startswith("| UKF"))
    ours = json.loads((sweep / "ukf" / "metrics.json").read_text())["results"]["trajectory"]["errors"]["selected"]["all"]
    assert f"| {ours['displacement']['at_6s']:.2f} | 10.58 |" in ukf   # ours, then the paper's
    assert "| 4.10 |" in md.split("## Table II")[1]                     # the paper's MTP-angle M=3 left turn
    assert r"\begin{tabular}" in (tmp_path / "table1.tex").read_text()
    for png in ("calibration.png", "mode_count.png"):
        assert (tmp_path / png).read_bytes()[:4] == b"\x89PNG"
    # The tiny world's 9 s scenes hold no sample 3 s after another: that figure is skipped, and said.
    assert "skipped — no turning test actor with a sample 3 s later" in md


def test_report_errors(tmp_path):
    r = cli("report.py", str(tmp_path / "nope"))
    assert r.returncode == 2 and "no such sweep folder" in r.stderr
    r = cli("report.py", str(tmp_path))
    assert r.returncode == 2 and "no */metrics.json" in r.stderr
