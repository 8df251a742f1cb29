"""The results page of an evaluation (report.html, mtp.evaluation.page): every sample's numbers agree with
the evaluation's own metrics, the drawn set is bounded, the page is self-contained — and, in a real
headless Chromium (Debian's chromium, driven by Playwright), it loads from file:// without console errors,
sorting and filtering change what is listed, a sample's picture shows, a screenshot is not blank.
Browser tests skip with the reason where no browser is installed and fail under MTP_REQUIRE_BROWSER=1."""
import json
import os
import re
import shutil

import numpy as np
import pytest

from conftest import DEBUG, cli, eval_cfg, user_error

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory, tiny_ckpt, shared_data_dir):
    """The tiny checkpoint and constant velocity evaluated on the debug world's test split."""
    from mtp.run.evaluate import evaluate

    root = tmp_path_factory.mktemp("page")
    model = evaluate(eval_cfg(root / "model", shared_data_dir, f"ckpt_path={tiny_ckpt}",
                              "evaluation.report.world=true"))
    cv = evaluate(eval_cfg(root / "cv", shared_data_dir, "baseline=cv", *DEBUG))
    return root, model, cv


def test_every_samples_numbers_agree_with_the_evaluation(evaluated):
    from mtp.evaluation.records import read_parquet

    root, res, _ = evaluated
    t = read_parquet(root / "model" / "samples.parquet")
    assert len(t["index"]) == res["samples"] > 0 and len(set(t["index"].tolist())) == res["samples"]
    traj = res["results"]["trajectory"]
    sel = traj["errors"]["selected"]["all"]["displacement"]
    assert float(np.mean(t["err_end"])) == pytest.approx(sel["final"], rel=1e-4)    # full futures: last step = H
    assert float(np.mean(t["err_1s"])) == pytest.approx(sel["at_1s"], rel=1e-4)
    board = traj["leaderboard"]["all"]
    assert float(np.mean(t["min_fde"])) == pytest.approx(board["min_fde_2"], rel=1e-4)      # M = 2: every mode
    assert float(np.mean(t["min_ade"])) == pytest.approx(board["nus_min_ade_2"], rel=1e-4)
    cv = res["results"]["difficulty"]["buckets"]
    n = sum(b["samples"] for b in cv.values())
    cv_mean = sum(b["cv_fde"] * b["samples"] for b in cv.values() if b["samples"]) / n
    assert float(np.mean(t["cv_fde"])) == pytest.approx(cv_mean, rel=1e-4)
    assert set(t["maneuver"].tolist()) <= {"left", "straight", "right"} and (t["p_top"] >= t["p_best"] - 1e-6).all()


def test_the_drawn_set_is_bounded_and_named(evaluated):
    from mtp.evaluation.records import read_parquet

    root, res, _ = evaluated
    t = read_parquet(root / "model" / "samples.parquet")
    drawn = json.loads((root / "model" / "pictures" / "drawn.json").read_text())
    values = sum(len(set(t[k].tolist())) for k in ("group", "maneuver", "speed_band"))
    assert 0 < len(drawn) <= 9 * values and res["records"]["pictures"] == len(drawn)
    worst = int(t["index"][int(np.argmax(t["err_end"]))])
    assert any(w.startswith("worst of group") for w in drawn[str(worst)])
    assert all((root / "model" / "pictures" / f"{i}.png").is_file() for i in drawn)


def test_the_page_is_one_self_contained_file(evaluated):
    root, res, _ = evaluated
    text = (root / "model" / "report.html").read_text()
    assert not re.search(r"""(src|href)=["'](https?:)?//""", text)        # nothing fetched from anywhere
    assert "<script src" not in text and "stylesheet" not in text
    data = json.loads(re.search(r'<script type="application/json" id="data">(.*?)</script>', text, re.S).group(1))
    assert len(data["cols"]["index"]) == res["samples"] and data["pics"]
    assert all(p["url"].startswith("data:image/png;base64,") for p in data["pics"].values())
    assert all(p["world"].startswith("data:image/jpeg;base64,") for p in data["pics"].values())   # on the map too
    assert res["records"]["world_pictures"] == res["records"]["pictures"]


def test_report_cli_makes_the_page_of_a_folder_and_refuses_what_is_not_one(evaluated, tmp_path):
    root, _, _ = evaluated
    out = tmp_path / "page.html"
    r = cli("report.py", str(root / "model"), "--html", "--out", str(out), "--compare", str(root / "cv"),
            "--beside", str(root / "cv"))
    assert r.returncode == 0, r.stderr[-2000:]
    text = out.read_text()
    data = json.loads(re.search(r'id="data">(.*?)</script>', text, re.S).group(1))
    assert data["compare"]["matched"] == len(data["cols"]["index"]) and data["compare"]["slices"]
    assert text.count("<tr><th>CV") == 2                # beside and as B in the headline
    r = cli("report.py", str(tmp_path / "nothing"), "--html")
    assert r.returncode == 2 and "no metrics.json" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_folder_without_records_still_gets_a_page_that_says_so(evaluated, tmp_path):
    from mtp.evaluation.page import write_page

    root, _, _ = evaluated
    (tmp_path / "old").mkdir()
    shutil.copy(root / "model" / "metrics.json", tmp_path / "old" / "metrics.json")
    assert "has no samples.parquet" in write_page(tmp_path / "old").read_text()
    with user_error("--compare needs both evaluations' samples.parquet"):
        write_page(root / "model", compare=tmp_path / "old")


# --- in a real browser ------------------------------------------------------------------------------------

def _browser():
    reason = None
    try:
        from playwright.sync_api import sync_playwright  # noqa: F401
    except ImportError:
        reason = "Playwright's Python package is not installed (pip install playwright)"
    if reason is None and not CHROMIUM:
        reason = "no Chromium here (apt-get install chromium)"
    if reason:
        if os.environ.get("MTP_REQUIRE_BROWSER") == "1":
            pytest.fail(f"MTP_REQUIRE_BROWSER=1: {reason}")
        pytest.skip(reason)
    return CHROMIUM


@pytest.fixture(scope="module")
def browser():
    path = _browser()
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=path, headless=True,
                              args=["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                                    "--disable-component-update", "--disable-sync", "--no-first-run"])
        yield b
        b.close()


def test_the_page_works_in_chromium(evaluated, browser, tmp_path):
    root, res, _ = evaluated
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto((root / "model" / "report.html").as_uri())
    page.wait_for_selector("#samples tbody tr")
    assert not errors, errors
    assert f"{res['samples']} samples" in page.inner_text("#count")

    def first(col):
        return page.eval_on_selector("#samples tbody tr", f"r => r.cells[{col}].textContent")

    keys = page.eval_on_selector_all("#samples thead th", "hs => hs.map(h => h.dataset.key)")
    col = keys.index("err_end")
    largest = float(first(col))
    page.click("#samples thead th[data-key=err_end]")                       # again: smallest first
    assert float(first(col)) < largest
    page.click("#samples thead th[data-key=err_end]")
    assert float(first(col)) == largest
    # a slice row filters the list to that slice
    value = page.eval_on_selector("table[data-slice=maneuver] tbody tr", "r => r.dataset.value")
    n = int(page.eval_on_selector("table[data-slice=maneuver] tbody tr", "r => r.cells[1].textContent"))
    page.click("table[data-slice=maneuver] tbody tr")
    assert page.inner_text("#count").startswith(f"{n} samples where maneuver = {value}")
    man = keys.index("maneuver")
    listed = page.eval_on_selector_all("#samples tbody tr", f"rs => rs.map(r => r.cells[{man}].textContent)")
    assert set(listed) == {value}
    page.click("#clear")
    # the worst sample is drawn: clicking it shows its picture
    page.click("#samples tbody tr")
    page.wait_for_selector("#picture img")
    assert page.eval_on_selector("#picture img", "i => i.complete && i.naturalWidth") > 0
    assert page.eval_on_selector("#picture img.world", "i => i.complete && i.naturalWidth") > 0
    shot = tmp_path / "page.png"
    page.screenshot(path=str(shot), full_page=False)
    import cv2

    img = cv2.imread(str(shot))
    assert img is not None and float(img.std()) > 10.0                     # not a blank page
    assert not errors, errors
    page.close()


def test_two_runs_side_by_side_in_chromium(evaluated, browser, tmp_path):
    from mtp.evaluation.page import write_page

    root, _, _ = evaluated
    out = write_page(root / "model", tmp_path / "ab.html", compare=root / "cv")
    page = browser.new_page()
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(out.as_uri())
    page.wait_for_selector("#cmp-slices tbody tr")
    assert "B = CV" in page.inner_text("#compare")
    rows = page.eval_on_selector_all("#cmp-samples tbody tr", "rs => rs.map(r => Math.abs(+r.cells[4].textContent))")
    assert rows and rows == sorted(rows, reverse=True)                 # the largest disagreements first
    page.click("#cmp-samples tbody tr")
    assert "track" in page.inner_text("#picture h3")
    assert not errors, errors
    page.close()
