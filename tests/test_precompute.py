import json
import os
import signal
import subprocess
import sys
import time

import pytest
from conftest import ROOT, compose, debug_overrides

from mtp.data.precompute import ManifestMismatch, assign_splits
from mtp.data.store import SCHEMA_VERSION, Shard, read_manifest
from mtp.run.builders import ensure_dataset
from mtp.run.configs import dataset_spec, shard_dir


def test_split_by_scene_3_1_1_by_a_stable_hash():
    ids = [f"s{i:04d}" for i in range(2000)]
    splits = assign_splits(ids, (3, 1, 1), seed=0)
    share = {s: list(splits.values()).count(s) / len(ids) for s in ("train", "val", "test")}
    assert abs(share["train"] - 0.6) < 0.03 and abs(share["val"] - 0.2) < 0.03 and abs(share["test"] - 0.2) < 0.03
    assert assign_splits(ids, (3, 1, 1), seed=0) == splits
    # a scene's split depends on its id alone: missing scenes move no other scene
    fewer = assign_splits(ids[::3], (3, 1, 1), seed=0)
    assert all(splits[sid] == split for sid, split in fewer.items())
    assert assign_splits(ids, (3, 1, 1), seed=1) != splits                 # the split seed reshuffles
    assert set(assign_splits(ids, (1, 0, 0), seed=0).values()) == {"train"}
    official = assign_splits(ids, (3, 1, 1), 0, official={"s0000": "test", "s0001": "train"})
    assert official["s0000"] == "test" and official["s0001"] == "train"
    with pytest.raises(ValueError, match="ratios"):
        assign_splits(ids, (1, 1))


def test_precompute_manifest_and_samples(tmp_path):
    cfg = compose("precompute", debug_overrides(tmp_path))
    out = ensure_dataset(cfg, progress=False)
    assert out == shard_dir(cfg) and out.name.startswith("synthetic-")
    m = read_manifest(out)
    assert m["complete"] and m["config_hash"] == dataset_spec(cfg).hash()
    assert m["config"]["raster"]["size"] == 64 and m["schema_version"] == SCHEMA_VERSION
    # No scene in two splits; every sample's scene belongs to its shard's split.
    seen = {}
    for entry in m["shards"]:
        shard = Shard(out / entry["file"])
        assert len(shard) == entry["samples"]
        for sid in set(shard.fields["scene_id"].tolist()):
            assert seen.setdefault(sid, entry["split"]) == entry["split"]
            assert m["scene_splits"][sid] == entry["split"]
        if len(shard):
            assert shard.raster(0).shape == (3, 64, 64)
    total = sum(c["samples"] for c in m["splits"].values())
    assert total > 100 and sum(m["splits"]["train"]["maneuvers"].values()) == m["splits"]["train"]["samples"]


def test_loader_settings_do_not_change_the_dataset(tmp_path):
    a = compose("precompute", debug_overrides(tmp_path))
    b = compose("precompute", debug_overrides(tmp_path, **{"data.loader.batch_size": 7, "workers": 2}))
    c = compose("precompute", debug_overrides(tmp_path, **{"raster.size": 32}))
    assert dataset_spec(a).hash() == dataset_spec(b).hash() != dataset_spec(c).hash()


def test_dropped_layers_are_another_dataset_and_none_dropped_is_the_one_before(tmp_path):
    from omegaconf import open_dict

    a = compose("precompute", debug_overrides(tmp_path))
    before = a.copy()
    with open_dict(before):
        del before.raster["drop_layers"]                   # the raster config as it was before the option
    c = compose("precompute", debug_overrides(tmp_path, **{"raster.drop_layers": "[lanes]"}))
    assert dataset_spec(a).hash() == dataset_spec(before).hash() != dataset_spec(c).hash()
    assert dataset_spec(c).raster.drop_layers == ("lanes",)


def test_manifest_of_another_config_is_refused(tmp_path):
    out = tmp_path / "fixed"
    a = compose("precompute", debug_overrides(tmp_path, **{"data.store.dir": out, "data.source.num_scenes": 2}))
    ensure_dataset(a, progress=False)
    b = compose("precompute", debug_overrides(tmp_path, **{"data.store.dir": out, "data.source.num_scenes": 3}))
    with pytest.raises(ManifestMismatch, match="another config"):
        ensure_dataset(b, progress=False)
    b.overwrite = True
    ensure_dataset(b, progress=False)
    assert read_manifest(out)["config_hash"] == dataset_spec(b).hash()


def _run_precompute(out, extra=()):
    cmd = [sys.executable, str(ROOT / "src" / "precompute.py"), *debug_overrides(out.parent),
           f"data.store.dir={out}", "data.store.scenes_per_shard=1", "data.source.num_scenes=6",
           f"hydra.run.dir={out.parent}/hydra-{out.name}", *extra]
    return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _content(out):
    files = {p.name: p.read_bytes() for p in sorted(out.glob("*.shard"))}
    m = json.loads((out / "manifest.json").read_text())
    m.pop("seconds")
    return files, m


@pytest.mark.slow
def test_kill_9_and_rerun_gives_the_same_content(tmp_path):
    clean = tmp_path / "clean"
    assert _run_precompute(clean).wait(timeout=300) == 0
    for delay_shards in (1, 3):  # kill after the first shard, and later
        out = tmp_path / f"killed{delay_shards}"
        proc = _run_precompute(out)
        deadline = time.time() + 120
        while len(list(out.glob("*.shard"))) < delay_shards and time.time() < deadline:
            time.sleep(0.02)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        m = read_manifest(out)
        assert m is None or not m["complete"]
        for p in out.glob("*.shard"):
            Shard(p)  # whatever is there is whole
        assert _run_precompute(out).wait(timeout=300) == 0
        assert not list(out.glob(".*tmp*"))
        assert _content(out) == _content(clean)


def test_precompute_cli_one_line_errors(tmp_path):
    cmd = [sys.executable, str(ROOT / "src" / "precompute.py"), "data=av2", f"data.root={tmp_path}/missing",
           f"paths.data_dir={tmp_path}", f"hydra.run.dir={tmp_path}/h"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "error:" in r.stderr and "does not exist" in r.stderr and "Traceback" not in r.stderr


def test_av2_precompute_reports_test_split_without_future(av2_dir, tmp_path):
    cfg = compose("precompute", ["data=av2", f"data.root={av2_dir}", "raster.size=32", "raster.resolution=1.875",
                                 f"paths.data_dir={tmp_path}", "workers=1"])
    m = read_manifest(ensure_dataset(cfg, progress=False))
    no_future = [s for c in m["splits"].values() for s in c["scenes_without_future"]]
    assert no_future == ["0a0af725-fbc3-41de-b969-3be718f694e2"]
    assert sum(c["samples"] for c in m["splits"].values()) >= 5


def test_a_worker_that_dies_is_an_error_not_a_hang(tmp_path):
    """An unguarded script (no ``if __name__ == "__main__":``) asks for a dataset: spawn re-runs it in each
    precompute worker, which would wait for its own parent's lock. The worker says why in one line and
    exits, and the parent stops with an error naming the folder instead of replacing workers forever."""
    from conftest import DEBUG_WORLD

    from mtp.run.configs import plain

    cfg = compose("precompute", debug_overrides(tmp_path))
    out = tmp_path / "shards" / "synthetic"
    script = tmp_path / "unguarded.py"          # imports what precompute needs only, so each worker starts fast
    script.write_text(
        "import json, sys\n"
        f"sys.path.insert(0, {str(ROOT / 'src')!r})\n"
        "from mtp.data.precompute import DatasetSpec, ensure\n"
        "from mtp.data.sources.synthetic import SyntheticSource\n"
        f"spec = DatasetSpec.from_config(json.loads({json.dumps(plain(cfg.data))!r}), "
        f"json.loads({json.dumps(plain(cfg.raster))!r}))\n"
        f"ensure(spec, {str(out)!r}, lambda: SyntheticSource(**{DEBUG_WORLD!r}), workers=2, progress=False)\n")
    t0 = time.monotonic()
    r = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=240, cwd=tmp_path)
    assert r.returncode != 0 and time.monotonic() - t0 < 200
    assert "asked for by a precompute worker while it imports the main script" in r.stderr
    assert r.stderr.strip().splitlines()[-1].startswith("RuntimeError: ")
    assert "a precompute worker process died" in r.stderr
    assert not read_manifest(out)["complete"]
