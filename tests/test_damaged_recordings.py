"""A damaged recording or map, as a careless user makes one (a cut download, a hand-edited file, a corrupt
digit), is one line or a counted skip: never a crash, runaway work or a silent loss. Every damaged copy is
made here from ../shared/data/interaction (docs/RELIABILITY.md, "Damaged recordings and maps")."""
import fcntl
import json
import logging
import re
import shutil

import numpy as np
import pytest

from conftest import DEBUG_CLI, cli, compose, sample_data, user_error
from faults import interaction_copy, osm_without_node, track_rows, write_rows
from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, InteractionSource, load_map
from mtp.data.sources.lanelet2_map import MapError, check_osm, read_lanelet2

ROOT = sample_data("interaction")
FT, EP0, OF = "DR_USA_Roundabout_FT", "DR_USA_Intersection_EP0", "DR_DEU_Roundabout_OF"


def _copy(tmp_path, locs=(FT, EP0, OF)):
    return interaction_copy(ROOT, tmp_path / "dr", locs)


# --- maps: lanelet2 never sees a file we have not checked ---------------------------------------

OSM = (ROOT / "maps" / f"{FT}.osm").read_text() if ROOT.is_dir() else ""
# (what a careless edit does, the edit, what the line must say); each of the first nine ended the process
# with signal 11 inside lanelet2 before the check (measured: lanelet2 1.2, the FT map of the sample)
MAP_DAMAGE = {
    "a node a way names is gone": (osm_without_node,
                                   r"line 1258: way 10055 names node 1457, which the file does not hold"),
    "a lanelet names a way that is gone": (
        lambda t: t.replace('<member type="way" ref="10035" role="left" />',
                            '<member type="way" ref="99999" role="left" />'),
        r"line 2202: relation 30000 names way 99999, which the file does not hold"),
    "a lanelet without its left bound": (lambda t: t.replace('<member type="way" ref="10035" role="left" />', ""),
                                         r"line 2201: lanelet 30000 has 0 'left' members \(expected exactly one way\)"),
    "a lanelet with two left bounds": (
        lambda t: t.replace('<member type="way" ref="10035" role="left" />',
                            '<member type="way" ref="10035" role="left" />'
                            '<member type="way" ref="10003" role="left" />'),
        r"line 2201: lanelet 30000 has 2 'left' members"),
    "a lanelet bound that is a node": (
        lambda t: t.replace('<member type="way" ref="10035" role="left" />',
                            '<member type="node" ref="1000" role="left" />'),
        r"line 2201: lanelet 30000 has 1 'left' members \(node\)"),
    "a way with no nodes": (lambda t: re.sub(r'(<way id="10071"[^>]*>)(.*?)(\s*<tag)', r"\1\3", t, count=1,
                                             flags=re.S), r"line 1459: way 10071 has no nodes"),
    "an nd without ref": (lambda t: t.replace('<nd ref="1216" />', "<nd />", 1), r"line 869: <nd> has no ref"),
    "a node id twice": (lambda t: t.replace('<node id="1001"', '<node id="1000"', 1),
                        r"line 4: node 1000 is defined twice"),
    "a lanelet with no members": (
        lambda t: t.replace('<member type="way" ref="10035" role="left" />\n    '
                            '<member type="way" ref="10003" role="right" />', ""),
        r"line 2201: lanelet 30000 has 0 'left' members"),
    # read by lanelet2 without a word before the check (the node put at 0, 0), or a lanelet lost
    "a latitude that is no number": (lambda t: t.replace('lat="0.00911042581"', 'lat="abc"'),
                                     r"line 3: node 1000: lat='abc' is not a number"),
    "a latitude out of range": (lambda t: t.replace('lat="0.00911042581"', 'lat="1e300"'),
                                r"line 3: node 1000: lat=1e300 is not a finite angle within ±90°"),
    "a relation without its type": (lambda t: t.replace('<tag k="type" v="lanelet" />', "", 1),
                                    r"line 2201: relation 30000 has no type tag"),
    "a cut download": (lambda t: t[:len(t) // 2], r"not a readable OSM XML file \(unclosed token at line \d+\)"),
    "an entity declaration": (lambda t: t.replace('<?xml version="1.0"?>',
                                                  '<?xml version="1.0"?><!DOCTYPE osm [<!ENTITY a "aaaa">]>'),
                              r"line 1: an XML entity declaration \(a\)"),
}


@pytest.mark.parametrize("case", list(MAP_DAMAGE))
def test_a_damaged_map_is_one_line_naming_the_file_and_the_first_broken_reference(tmp_path, case):
    edit, says = MAP_DAMAGE[case]
    path = tmp_path / f"{FT}.osm"
    path.write_text(edit(OSM))
    with pytest.raises(MapError, match=re.escape(str(path)) + ": " + says) as err:
        check_osm(path)
    assert "\n" not in str(err.value)


def test_every_real_map_passes_the_check_and_reads_as_before(tmp_path):
    """The check refuses nothing of the real maps; the map read through the child is the one lanelet2
    gives in this process (every lanelet's centre line and successors, the line strings by type)."""
    import lanelet2
    from lanelet2.io import Origin
    from lanelet2.projection import UtmProjector

    for path in sorted((ROOT / "maps").glob("*.osm")):
        counts = check_osm(path)
        assert counts["nodes"] > 400 and counts["relations"] > 50
    path = ROOT / "maps" / f"{FT}.osm"
    raw = read_lanelet2(path)
    lmap, _ = lanelet2.io.loadRobust(str(path), UtmProjector(Origin(0, 0)))
    graph = lanelet2.routing.RoutingGraph(lmap, lanelet2.traffic_rules.create(
        lanelet2.traffic_rules.Locations.Germany, lanelet2.traffic_rules.Participants.Vehicle))
    here = {int(ll.id): ll for ll in lmap.laneletLayer}
    assert sorted(here) == sorted(x["id"] for x in raw["lanelets"])
    for x in raw["lanelets"]:
        ll = here[x["id"]]
        assert x["centre"] == [[p.x, p.y] for p in ll.centerline]               # exact: JSON keeps every digit
        assert sorted(x["succ"]) == sorted(int(s.id) for s in graph.following(ll) if not s.inverted())
    kinds = sorted(str(ls.attributes["type"]) for ls in lmap.lineStringLayer if "type" in ls.attributes)
    assert sorted(x["type"] for x in raw["lines"] if x["type"] is not None) == kinds


def test_a_crash_no_check_foresaw_is_an_error_naming_the_map(tmp_path, monkeypatch):
    """lanelet2 runs in a child process: were the check to miss a damage, the crash (SIGSEGV here, from
    a missing node with the check switched off) is one line naming the map, and the caller lives on."""
    from mtp.data.sources import lanelet2_map

    path = tmp_path / f"{FT}.osm"
    path.write_text(osm_without_node(OSM))
    monkeypatch.setattr(lanelet2_map, "check_osm", lambda p: {})
    with pytest.raises(MapError, match=re.escape(str(path)) + r": lanelet2 crashed reading the map \(SIGSEGV\)"):
        lanelet2_map.read_lanelet2(path)


def test_a_damaged_map_skips_its_location_counted_in_precompute_and_train(tmp_path):
    """From the command line (where the crash was): precompute and train end with status 2 and one
    line naming the map; with a higher data.max_failed_fraction precompute finishes the other
    locations and counts the damaged one's windows with the reason."""
    root = _copy(tmp_path)
    osm = root / "maps" / f"{FT}.osm"
    osm.write_text(osm_without_node(OSM))
    common = [f"data.root={root}", "raster=debug", "data.split.official=false", "workers=1"]
    r = cli("precompute.py", "data=interaction", *common, f"paths.data_dir={tmp_path}/data")
    assert r.returncode == 2, r.stderr[-2000:]
    last = r.stderr.strip().splitlines()[-1]
    assert last.startswith("error: ") and f"{osm}: line 1258: way 10055 names node 1457" in last
    assert "of 27 scenes were skipped" in last
    r = cli("train.py", "experiment=interaction", *common, "backbone=tiny_cnn", "trainer=cpu", "trainer.max_steps=1",
            f"paths.data_dir={tmp_path}/data", f"hydra.run.dir={tmp_path}/run", "logger=none")
    assert r.returncode == 2 and "names node 1457" in r.stderr.strip().splitlines()[-1], r.stderr[-2000:]
    assert not (tmp_path / "run" / ".hydra").exists()                 # refused: no record of a run that never ran

    from mtp.data.store import read_manifest
    from mtp.run.builders import ensure_dataset

    cfg = compose("precompute", ["data=interaction", *common, "data.max_failed_fraction=0.5",
                                 f"paths.data_dir={tmp_path}/d2"])
    m = read_manifest(ensure_dataset(cfg, progress=False))
    ft = {k: v for k, v in m["skipped_scenes"].items() if k.startswith(FT)}
    assert len(ft) == 9 == len(m["skipped_scenes"]) and all("names node 1457" in v for v in ft.values())
    assert m["source"]["empty_locations"][FT].endswith("names node 1457, which the file does not hold")
    assert m["splits"]["train"]["samples"] > 0 and m["scenes"]["found"] == 27


def test_eval_on_a_damaged_map_is_one_line(tmp_path, tiny_ckpt):
    from conftest import eval_cfg

    from mtp.run.evaluate import evaluate

    root = _copy(tmp_path, locs=(FT,))
    (root / "maps" / f"{FT}.osm").write_text(MAP_DAMAGE["a lanelet with two left bounds"][0](OSM))
    load_map.cache_clear()
    with user_error(r"no INTERACTION recordings of DR_USA_Roundabout_FT .*lanelet 30000 has 2 'left' members"):
        evaluate(eval_cfg(tmp_path / "e", tmp_path / "data", "data=interaction", f"data.root={root}", "split=all",
                          f"ckpt_path={tiny_ckpt}"))


# --- recordings: the work follows from the rows; every recording accounted for ------------------

def test_a_corrupt_frame_id_is_left_out_counted_and_named_and_the_work_stays_bounded(tmp_path, caplog):
    """One row's frame_id off by orders of magnitude made millions of windows (a half-gigabyte manifest):
    now that row is left out, counted per recording, and named (file, row, track); the windows and
    samples are those of the file without it. A whole (short) track far beyond an empty stretch of the
    recording, and a pedestrian row, likewise."""
    root, without = _copy(tmp_path / "b"), _copy(tmp_path / "a")
    path = root / "recorded_trackfiles" / FT / "vehicle_tracks_000.csv"
    header, rows = track_rows(path)
    f = rows[499].split(",")
    track = f[0]
    f[1] = f[1] + "0000"                                    # a corrupt digit: frame 102 -> 1020000
    far = [",".join(["9999", str(5_000_000 + k), str(100 * (5_000_000 + k))] + r.split(",")[3:])
           for k, r in enumerate(rows[:3])]                  # a 3-row track 5 million frames away
    write_rows(path, header, rows[:499] + [",".join(f)] + rows[500:] + far)
    write_rows(without / path.relative_to(root), header, rows[:499] + rows[500:])
    ped = root / "recorded_trackfiles" / FT / "pedestrian_tracks_000.csv"
    p_header, p_rows = track_rows(ped)
    g = p_rows[5].split(",")
    g[1] = str(int(g[1]) + 3_000_000)
    write_rows(ped, p_header, p_rows[:5] + [",".join(g)] + p_rows[6:])
    write_rows(without / ped.relative_to(root), p_header, p_rows[:5] + p_rows[6:])
    with caplog.at_level(logging.WARNING, logger="mtp.data.sources.interaction"):
        src = InteractionSource(root)
    clean = InteractionSource(without)
    assert src.scene_ids() == clean.scene_ids() == InteractionSource(ROOT).scene_ids()
    rec = src.accounting()["recordings"][f"{FT}_000"]
    assert rec["rows_left_out"] == {"frame_id: more than 100 frames from the rest of its track": 2,
                                    "frame_id: beyond 3000 frames without any row": 3}
    assert rec["rows"] == rec["rows_kept"] + 5 == len(rows) + 3 + len(p_rows)          # the counts add up
    said = [r.getMessage() for r in caplog.records if "left out" in r.getMessage()]
    assert said == [f"{path}: row 500: track {track} frame_id 1020000; its timestamp_ms {f[2]} says frame "
                    f"{int(f[2]) // 100}: left out (2 rows: frame_id: more than 100 frames from the rest of its "
                    f"track, 3 rows: frame_id: beyond 3000 frames without any row; 5 in all)"]
    for sid in src.scene_ids():                              # the scenes are those of the files without the rows
        a, b = clean.load(sid).tracks, src.load(sid).tracks
        assert a.ids == b.ids and np.array_equal(a.valid, b.valid), sid
        assert np.array_equal(np.nan_to_num(a.position), np.nan_to_num(b.position)), sid


def test_recordings_that_yield_nothing_are_listed_and_counted_in_recordings(tmp_path, caplog):
    """A header-only file (a cut download), a recording shorter than one window and an empty file are
    listed per recording with the reason; the failed fraction is counted in recordings (3 of 6), not as
    one "scene" each beside 27 windows; a location that yields nothing says so."""
    from mtp.data.precompute import DatasetErrors, check_failures

    root = _copy(tmp_path)
    folder = root / "recorded_trackfiles"
    header, rows = track_rows(folder / EP0 / "vehicle_tracks_000.csv")
    (folder / EP0 / "vehicle_tracks_001.csv").write_text(header + "\n")
    of_rows = track_rows(folder / OF / "vehicle_tracks_000.csv")[1]
    write_rows(folder / OF / "vehicle_tracks_001.csv", header, [r for r in of_rows
                                                            if int(r.split(",")[1]) <= 50])
    (folder / OF / "vehicle_tracks_002.csv").write_text("")
    (folder / "DR_USA_Intersection_GL").mkdir()
    shutil.copy(ROOT / "maps" / "DR_USA_Intersection_GL.osm", root / "maps")
    (folder / "DR_USA_Intersection_GL" / "vehicle_tracks_000.csv").write_text(header + "\n")
    with caplog.at_level(logging.WARNING, logger="mtp.data.sources.interaction"):
        src = InteractionSource(root)
    acc = src.accounting()
    assert acc["found"] == 7 and acc["unit"] == "recordings"
    assert acc["skipped"] == {
        f"{EP0}_001": f"{folder / EP0 / 'vehicle_tracks_001.csv'}: no vehicle rows (only the header: a cut download?)",
        f"{OF}_001": f"{folder / OF / 'vehicle_tracks_001.csv'}: 50 frames of vehicle rows, shorter than one window "
                     f"(10 history + 1 + 60 future frames)",
        f"{OF}_002": f"{folder / OF / 'vehicle_tracks_002.csv'}: an empty file (0 bytes: a cut download?)",
        "DR_USA_Intersection_GL_000": f"{folder / 'DR_USA_Intersection_GL' / 'vehicle_tracks_000.csv'}: no vehicle "
                                      f"rows (only the header: a cut download?)"}
    assert list(acc["empty_locations"]) == ["DR_USA_Intersection_GL"]
    assert any("location DR_USA_Intersection_GL yields no scene" in r.getMessage() for r in caplog.records)
    assert len(src.scene_ids()) == 27 and not src.skipped()
    manifest = {"skipped_scenes": {}, "scenes": {"found": 27}, "source": acc}
    with pytest.raises(DatasetErrors, match=r"4 of 7 recordings were skipped \(more than data.max_failed_fraction="
                                            r"0.05\).*\(all in manifest.json: source.skipped\)"):
        check_failures(manifest, tmp_path, False, 0.05)
    check_failures(manifest, tmp_path, False, 0.6)
    for r in acc["recordings"].values():                                  # rows made + rows left out = rows held
        assert r["rows"] == r["rows_kept"] + sum(r["rows_left_out"].values())


def test_precompute_states_its_plan_and_refuses_one_beyond_the_bound(tmp_path, caplog):
    from mtp.data.precompute import DatasetSpec, ensure
    from mtp.data.sources.synthetic import SyntheticSource

    cfg = compose("precompute", ["data=debug", "raster=debug", f"paths.data_dir={tmp_path}"])
    from omegaconf import OmegaConf

    data = OmegaConf.to_container(cfg.data, resolve=True)
    world = {k: v for k, v in data["source"].items() if k != "_target_"}
    spec = DatasetSpec.from_config(data, OmegaConf.to_container(cfg.raster, resolve=True))
    out = tmp_path / "shards" / "x"
    with user_error(r"precompute would make 5 scenes in about 3 shards, more than data.max_plan_scenes=4; if the "
                    r"source really holds that many, raise it \(or null: no bound\)"):
        ensure(spec, out, lambda: SyntheticSource(**world), workers=1, progress=False, max_plan_scenes=4)
    assert not out.exists() and not (out.parent / ".x.lock").exists()   # refused: nothing written, no lock left
    # a billion scenes asked, three taken: not one id more is listed (it ran out of memory after 41 s)
    import dataclasses
    import time

    small = dataclasses.replace(spec, max_scenes=3)
    start = time.perf_counter()
    with caplog.at_level(logging.INFO, logger="mtp.data.precompute"):
        m = ensure(small, tmp_path / "shards" / "y", lambda: SyntheticSource(**{**world, "num_scenes": 10**9}),
                   workers=1, progress=False, max_plan_scenes=None)
    assert time.perf_counter() - start < 60 and m["scenes"]["asked"] == 3
    assert any(r.getMessage().startswith("plan: 3 scenes (train ") for r in caplog.records)


def test_a_refused_precompute_leaves_no_lock_file(tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    r = cli("precompute.py", "data=debug", "raster=debug", f"data.store.dir={mine}", f"paths.data_dir={tmp_path}",
            "workers=1", f"hydra.run.dir={tmp_path}/h")
    assert r.returncode == 2 and "not a dataset mtp made" in r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h", "mine"]      # no .mine.lock beside it
    assert (mine / "thesis.tex").read_text() == "years of work"


# --- a refused training changes nothing of the run folder's record --------------------------------

def test_a_refused_training_leaves_the_run_folders_record_as_it_was(tmp_path):
    run = tmp_path / "run"
    common = [*DEBUG_CLI, f"paths.data_dir={tmp_path}/data", f"hydra.run.dir={run}", "trainer.max_steps=2",
              "trainer.limit_val_batches=1"]
    r = cli("train.py", *common)
    assert r.returncode == 0, r.stderr[-2000:]
    record = {p.name: p.read_bytes() for p in (run / ".hydra").iterdir()}
    assert sorted(record) == ["config.yaml", "hydra.yaml", "overrides.yaml"]
    r = cli("train.py", *common, "model.head.hidden=[16]")                      # resume refused: another config
    assert r.returncode == 2 and "cannot resume, it was trained with another config" in r.stderr
    with open(run / ".mtp-train.lock", "a") as held:                            # a folder in use
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        r = cli("train.py", *common, "trainer.max_steps=3")
    assert r.returncode == 2 and "another training is running in this folder" in r.stderr
    assert {p.name: p.read_bytes() for p in (run / ".hydra").iterdir()} == record
    assert not list(run.glob(".hydra-staged-*"))
    r = cli("train.py", *common, "trainer.max_steps=3")                         # trained on: its record replaces it
    assert r.returncode == 0, r.stderr[-2000:]
    assert "trainer.max_steps=3" in (run / ".hydra" / "overrides.yaml").read_text()
    assert not list(run.glob(".hydra-staged-*"))


def test_a_killed_trainings_staged_record_goes_with_the_next(tmp_path):
    from mtp.run import record

    run = tmp_path / "run"
    (run / ".hydra-staged-999999999").mkdir(parents=True)                    # no such process
    (run / ".hydra-staged-999999999" / "config.yaml").write_text("x: 1\n")
    (run / ".hydra-staged-1").mkdir()                                        # pid 1 lives: left alone
    record.stage(run, ".hydra-staged-123")
    assert sorted(p.name for p in run.iterdir()) == [".hydra-staged-1"]
    record.discard()


# --- values of the wrong kind, held-out locations, small cases --------------------------------------

def test_a_single_value_where_a_list_belongs_is_a_one_item_list(tmp_path):
    from mtp.run.precheck import precheck

    cfg = compose("train", ["experiment=interaction", f"data.root={ROOT}", f"data.source.locations={FT}",
                            "model.inputs=state", "model.head.hidden=64", f"paths.run_dir={tmp_path}"])
    precheck(cfg)
    assert list(cfg.data.source.locations) == [FT] and list(cfg.model.inputs) == ["state"]
    assert list(cfg.model.head.hidden) == [64]
    assert InteractionSource(ROOT, locations=FT).locations == (FT,)             # and in Python
    cfg = compose("train", ["data=mix", "data.sources.synthetic.samples.actor_types=vehicle",
                            f"paths.run_dir={tmp_path}"])
    precheck(cfg)
    assert list(cfg.data.sources.synthetic.samples.actor_types) == ["vehicle"]
    for key, value, says in (("raster.actor_position", "0.5", r"raster.actor_position: expected a list of 2 values"),
                             ("data.split.ratios", "3", r"data.split.ratios: expected a list of 3 values")):
        with user_error(says):
            precheck(compose("train", [f"{key}={value}", f"paths.run_dir={tmp_path}"]))


def test_a_held_out_location_named_is_warned_and_recorded(tmp_path, caplog):
    from mtp.data.store import read_manifest
    from mtp.run.builders import ensure_dataset

    root = _copy(tmp_path, locs=(FT,))
    held = HELD_OUT_LOCATIONS[0]
    shutil.copytree(root / "recorded_trackfiles" / FT, root / "recorded_trackfiles" / held)
    shutil.copy(root / "maps" / f"{FT}.osm", root / "maps" / f"{held}.osm")
    with caplog.at_level(logging.WARNING, logger="mtp.data.sources.interaction"):
        cfg = compose("precompute", ["data=interaction", f"data.root={root}", f"data.source.locations=[{FT},{held}]",
                                     "raster=debug", "data.split.official=false", f"paths.data_dir={tmp_path}/d",
                                     "workers=1", "data.samples.stride=20"])
        m = read_manifest(ensure_dataset(cfg, progress=False))
    assert m["source"]["held_out_locations_read"] == [held]
    assert any(f"names {held}, held out from training" in r.getMessage() for r in caplog.records)


def test_the_official_split_on_too_few_recordings_names_the_option_that_applies(tmp_path):
    from mtp.run.train import _check_splits

    manifest = {"format": "mtp-dataset", "config": {"split": {"official": True}}, "complete": True,
                "splits": {"train": {"scenes": 18, "samples": 9}, "val": {"scenes": 0, "samples": 0},
                           "test": {"scenes": 9, "samples": 4}}}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    with user_error(r"the val split of the source's own split \(data.split.official=true: train 18, val 0, test 9 "
                    r"scenes\) holds no scenes: .*split by scene instead with data.split.official=false"):
        _check_splits(tmp_path)


def test_an_av2_map_without_lanes_is_refused(tmp_path, av2_dir):
    from mtp.data.sources.av2 import AV2FormatError
    from mtp.data.sources.av2 import load_map as av2_map

    path = next(av2_dir.rglob("log_map_archive_*.json"))
    raw = json.loads(path.read_text())
    raw["lane_segments"] = {}
    bad = tmp_path / path.name
    bad.write_text(json.dumps(raw))
    with pytest.raises(AV2FormatError, match=re.escape(str(bad)) + r": the map holds no lane_segments"):
        av2_map(bad)
    bad.write_text("[1, 2]")
    with pytest.raises(AV2FormatError, match=r"an AV2 map is a JSON object, this file holds a list"):
        av2_map(bad)


def test_a_recording_that_starts_late_costs_what_its_rows_hold(tmp_path):
    """Frames and timestamps shifted by a million (consistent, so nothing is left out): the windows are
    only those whose sample steps hold its rows (on the grid from frame 1: the unshifted nine, shifted, and
    the one before them whose last steps reach frame 1,000,001), not ten thousand; the recording's arrays
    span its rows' 900 frames; every shifted window holds the unshifted one's tracks."""
    shift = 1_000_000
    root = _copy(tmp_path / "b", locs=(FT,))
    for kind in ("vehicle", "pedestrian"):
        path = root / "recorded_trackfiles" / FT / f"{kind}_tracks_000.csv"
        header, rows = track_rows(path)
        out = []
        for r in rows:
            f = r.split(",")
            f[1], f[2] = str(int(f[1]) + shift), str(int(f[2]) + 100 * shift)
            out.append(",".join(f))
        write_rows(path, header, out)
    late, plain = InteractionSource(root), InteractionSource(_copy(tmp_path / "a", locs=(FT,)))
    assert late.accounting()["rows_left_out"] == {}
    ids = late.scene_ids()
    assert sorted(ids) == sorted(f"{FT}_000@{k:04d}" for k in range(shift // 100 - 1, shift // 100 + 9))
    rec = late._recording(FT, "000")
    assert rec.first_frame == shift + 1 and rec.pos.shape[1] == 900                 # 900 frames held, not 10^6
    for k, sid in enumerate(plain.scene_ids()):
        a, b = plain.load(sid).tracks, late.load(f"{FT}_000@{shift // 100 + k:04d}").tracks
        assert a.ids == b.ids and np.array_equal(a.valid, b.valid)
        assert np.array_equal(np.nan_to_num(a.position), np.nan_to_num(b.position))
