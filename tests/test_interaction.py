"""INTERACTION reader (the DR release layout) on the sample in ../shared/data/interaction: a vehicle's
position, heading, velocity and box at a frame as its CSV row says; a lanelet's centre line in the
tracks' frame, checked against a hand projection of the OSM nodes; the split by recording; every
validation case counted; precompute end to end. Needs lanelet2 (the interaction extra)."""
import csv
import json
import math
import re
import shutil

import numpy as np
import pytest

from conftest import compose, sample_data, user_error
from mtp.data.sources.interaction import HELD_OUT_LOCATIONS, InteractionSource
from mtp.data.validate import SceneError, ValidationConfig, validate_scene

ROOT = sample_data("interaction")
FT = "DR_USA_Roundabout_FT"


@pytest.fixture(scope="module")
def source():
    return InteractionSource(ROOT)


def _rows(loc, kind="vehicle"):
    with open(ROOT / "recorded_trackfiles" / loc / f"{kind}_tracks_000.csv") as f:
        return list(csv.DictReader(f))


def test_a_vehicle_at_a_frame_is_its_csv_row(source):
    assert source.locations == ("DR_DEU_Roundabout_OF", "DR_USA_Intersection_EP0", FT)
    rows = _rows(FT)
    for scene_id, step in ((f"{FT}_000@0000", 0), (f"{FT}_000@0003", 17)):     # window k starts at frame 1 + 100 k
        scene = source.load(scene_id)
        frame = int(scene_id[-4:]) * 100 + 1 + step
        row = next(r for r in rows if int(r["frame_id"]) == frame)
        tr = scene.tracks
        i = tr.ids.index(row["track_id"])
        assert tr.valid[i, step] and tr.object_type[i] == "vehicle" and tr.category[i] == 2
        assert tr.position[i, step].tolist() == [float(row["x"]), float(row["y"])]
        assert tr.heading[i, step] == float(row["psi_rad"])
        assert tr.velocity[i, step].tolist() == [float(row["vx"]), float(row["vy"])]
        lengths = [float(r["length"]) for r in rows if r["track_id"] == row["track_id"]]
        assert tr.size[i, 0] == pytest.approx(np.median(lengths))
        assert tr.num_steps == 100 + 10 + 60 and scene.meta["frames"] == [frame - step, frame - step + 169]
    peds = _rows(FT, "pedestrian")
    scene = source.load(f"{FT}_000@0006")                       # frames 601-770: P1 appears at 681
    k = scene.tracks.ids.index("P1")
    assert scene.tracks.object_type[k] == "other" and scene.tracks.category[k] == 0
    first = next(r for r in peds if r["track_id"] == "P1")
    step = int(first["frame_id"]) - 601
    assert scene.tracks.position[k, step].tolist() == [float(first["x"]), float(first["y"])]
    assert scene.tracks.heading[k, step] == pytest.approx(math.atan2(float(first["vy"]), float(first["vx"])))


def _node(osm: str, nid: str) -> np.ndarray:
    """A node projected by hand: transverse Mercator about lon 3° (UTM zone 31, k0 0.9996) reduces,
    this close to (0, 0), to metres per degree along the equator and the meridian times the zone's
    scale factor 3° off its central meridian; minus the origin's, as UtmProjector(Origin(0, 0)) does."""
    m = re.search(rf'<node id="{nid}"[^>]*lat="([-0-9.e]+)" lon="([-0-9.e]+)"', osm)
    lat, lon = float(m.group(1)), float(m.group(2))
    k = 0.9996 * (1 + math.radians(3.0) ** 2 / 2)
    return np.array([lon * 111_319.49 * k, lat * 110_574.3 * k])


def test_a_lanelets_centre_line_is_in_the_tracks_frame(source):
    scene = source.load(f"{FT}_000@0000")
    osm = (ROOT / "maps" / f"{FT}.osm").read_text()
    lane = scene.map.lanes[30047]                           # left way 10055 (1457 -> 1658), right 10143 (1197 -> 1356)
    ends = lane.centerline[[0, -1]]
    by_hand = np.stack([(_node(osm, "1457") + _node(osm, "1197")) / 2, (_node(osm, "1658") + _node(osm, "1356")) / 2])
    assert np.abs(ends - by_hand).max() < 0.5 or np.abs(ends - by_hand[::-1]).max() < 0.5, (ends, by_hand)
    m = scene.map
    assert len(m.lanes) == 48 and len(m.keepout_areas) == 6 and len(m.stop_signs) == 5   # 5 usR1-1 signs
    assert len(m.crosswalks) == 9                          # 18 pedestrian_marking edges, paired
    assert sum(bool(ln.successors) for ln in m.lanes.values()) >= 40   # the roundabout is connected
    # the tracks drive on the lanelets: nearly every vehicle position lies inside a lanelet polygon
    import cv2
    tr = scene.tracks
    pts = tr.position[tr.valid & (np.array(tr.object_type) == "vehicle")[:, None]]
    inside = np.zeros(len(pts), bool)
    for poly in m.drivable_areas:
        c = poly.astype(np.float32).reshape(-1, 1, 2)
        inside |= np.array([cv2.pointPolygonTest(c, (float(x), float(y)), False) >= 0 for x, y in pts])
    assert inside.mean() > 0.95


def _copy(tmp_path, locs=(FT,), recordings=("000",)):
    root = tmp_path / "dr"
    (root / "maps").mkdir(parents=True)
    for loc in locs:
        shutil.copy(ROOT / "maps" / f"{loc}.osm", root / "maps")
        folder = root / "recorded_trackfiles" / loc
        folder.mkdir(parents=True)
        for rec in recordings:
            for kind in ("vehicle", "pedestrian"):
                shutil.copy(ROOT / "recorded_trackfiles" / loc / f"{kind}_tracks_000.csv",
                            folder / f"{kind}_tracks_{rec}.csv")
    return root


def test_splits_go_by_recording_and_are_stable(tmp_path):
    root = _copy(tmp_path, recordings=[f"{i:03d}" for i in range(6)])
    src = InteractionSource(root)
    by_rec = {}
    for sid in src.scene_ids():
        by_rec.setdefault(sid.split("@")[0], set()).add(src.official_split(sid))
    assert all(len(s) == 1 for s in by_rec.values())                 # no recording straddles splits
    assert {next(iter(s)) for s in by_rec.values()} == {"train", "val", "test"}
    (root / "recorded_trackfiles" / FT / "vehicle_tracks_002.csv").unlink()
    fewer = InteractionSource(root)
    for sid in fewer.scene_ids():                                     # a recording gone moves no other
        assert fewer.official_split(sid) == src.official_split(sid)


def test_every_validation_case_is_counted(tmp_path):
    root = _copy(tmp_path, locs=(FT, "DR_USA_Intersection_EP0"))
    path = root / "recorded_trackfiles" / FT / "vehicle_tracks_000.csv"
    lines = path.read_text().splitlines()
    header, rows = lines[0], lines[1:]
    cols = header.split(",")
    # track 1: a row repeated 30 m off; track 2: frames 20-24 missing, its frame-30 timestamp 50 ms off; a NaN
    # x at a valid row of track 4; track 5 typed 'tram'
    dup = rows[10].split(",")
    dup[cols.index("x")] = str(float(dup[cols.index("x")]) + 30)
    keep = []
    for r in rows:
        f = r.split(",")
        tid, frame = f[0], int(f[1])
        if tid == "2" and 20 <= frame <= 24:
            continue
        if tid == "4" and frame == 15:
            f[cols.index("x")] = "nan"
        if tid == "2" and frame == 30:
            f[cols.index("timestamp_ms")] = str(int(f[2]) + 50)
        if tid == "5":
            f[cols.index("agent_type")] = "tram"
        keep.append(",".join(f))
    path.write_text("\n".join([header, *keep, ",".join(dup)]) + "\n")
    (root / "maps" / "DR_USA_Intersection_EP0.osm").write_text("<osm> not a map")
    src = InteractionSource(root)
    skipped = src.skipped()
    assert skipped and all(k.startswith("DR_USA_Intersection_EP0_000@") for k in skipped)
    assert all("not a readable OSM XML file" in v for v in skipped.values())
    scene = src.load(f"{FT}_000@0000")
    counts = scene.meta["reader_dropped"]["tracks"]
    assert counts["frame_id: frames missing inside a track"] == 5
    assert counts["timestamp_ms: not 100 x frame_id"] == 1
    assert counts["agent_type: 'tram' read as a vehicle"] == sum(1 for r in keep if r.split(",")[0] == "5" and
                                                                 int(r.split(",")[1]) <= 170)
    with pytest.raises(SceneError, match=r"track 1: rows \(track_id/frame_id\) has 1 duplicated rows"):
        validate_scene(scene, ValidationConfig(), src.track_fields)
    cleaned, report = validate_scene(scene, ValidationConfig(on_error="drop"), src.track_fields)
    assert report["dropped"]["tracks"]["track_id/frame_id: duplicated"] == 1
    assert report["dropped"]["tracks"]["x/y: non-finite"] == 1
    assert report["dropped"]["tracks"]["frame_id: frames missing inside a track"] == 5
    assert not cleaned.tracks.valid[cleaned.tracks.ids.index("1")].any()
    (root / "recorded_trackfiles" / FT / "vehicle_tracks_001.csv").write_text("garbage\x00\x01,\n1,2\n")
    assert "cannot read the track file" in InteractionSource(root).accounting()["skipped"][f"{FT}_001"]


def test_locations_held_out_and_missing(tmp_path):
    root = _copy(tmp_path)
    shutil.copytree(root / "recorded_trackfiles" / FT, root / "recorded_trackfiles" / HELD_OUT_LOCATIONS[0])
    shutil.copy(root / "maps" / f"{FT}.osm", root / "maps" / f"{HELD_OUT_LOCATIONS[0]}.osm")
    assert InteractionSource(root).locations == (FT,)                 # held out: never read unless named
    assert HELD_OUT_LOCATIONS[0] in InteractionSource(root, locations=[HELD_OUT_LOCATIONS[0]]).locations
    with user_error(r"data.source.locations: DR_USA_Intersection_GL not under .*recorded_trackfiles \(there: "):
        InteractionSource(root, locations=["DR_USA_Intersection_GL"])


def test_precompute_end_to_end(tmp_path):
    from mtp.data.store import read_manifest
    from mtp.run.builders import ensure_dataset

    cfg = compose("precompute", ["data=interaction", f"data.root={ROOT}", "raster=debug", "data.samples.stride=10",
                                 f"paths.data_dir={tmp_path}/data", "workers=1"])
    m = read_manifest(ensure_dataset(cfg, progress=False))
    assert m["scenes"]["found"] == 27 and not m["skipped_scenes"]
    n = sum(s["samples"] for s in m["splits"].values())
    # every moving vehicle step with a full window, at a 1-s grid: counted straight from the CSVs
    expected = 0
    for loc in ("DR_DEU_Roundabout_OF", "DR_USA_Intersection_EP0", FT):
        tracks = {}
        for r in _rows(loc):
            tracks.setdefault(r["track_id"], {})[int(r["frame_id"])] = (float(r["x"]), float(r["y"]))
        last = max(f for t in tracks.values() for f in t)
        for t in tracks.values():
            for f in range(11, last - 60 + 1, 10):                  # frame of step t = P + 10 j of any window
                window = range(f - 10, f + 61)
                if f - 10 < 1 or not all(g in t for g in range(f, f + 61)):
                    continue
                pts = [t[g] for g in window if g in t]
                if math.dist(pts[0], pts[-1]) >= 2.0:
                    expected += 1
    assert n == expected
    assert m["dropped_elements"]["map_features"]["virtual: not drawn"] > 0


def test_without_lanelet2_the_hint_is_one_line(tmp_path, monkeypatch):
    import sys

    from mtp.data.sources import interaction

    root = _copy(tmp_path)
    monkeypatch.setitem(sys.modules, "lanelet2", None)           # as if not installed
    interaction.load_map.cache_clear()
    with user_error(r"data=interaction reads lanelet2 maps with the lanelet2 package: "
                    r"pip install -e '.\[interaction\]'"):
        interaction.load_map(str(root / "maps" / f"{FT}.osm"))


def test_locations_scored_in_one_pass_equal_each_location_alone(tmp_path, tiny_ckpt):
    """``evaluation.group_by`` by the location in the scene id: each group's numbers are those of an
    evaluation of that location alone (``data.source.locations=[<one>]``), and the groups add up."""
    from conftest import eval_cfg

    from mtp.data.sources.interaction import LOCATION_OF_SCENE
    from mtp.run.evaluate import evaluate

    data = ["data=interaction", f"data.root={ROOT}", "data.samples.stride=10", "split=all", f"ckpt_path={tiny_ckpt}"]
    pooled = evaluate(eval_cfg(tmp_path / "all", tmp_path / "data", *data,
                               f"evaluation.group_by='{LOCATION_OF_SCENE}'"))
    groups = pooled["groups"]
    assert pooled["group_by"] == LOCATION_OF_SCENE
    assert sorted(groups) == ["DR_DEU_Roundabout_OF", "DR_USA_Intersection_EP0", FT]
    assert sum(g["samples"] for g in groups.values()) == pooled["samples"] > 0
    for loc, g in groups.items():
        alone = evaluate(eval_cfg(tmp_path / loc, tmp_path / "data", *data, f"data.source.locations=[{loc}]",
                                  "evaluation.report.samples=false"))    # numbers only: no page pictures either
        saved = json.loads((tmp_path / "all" / "groups" / loc / "metrics.json").read_text())
        assert g["samples"] == alone["samples"] == saved["samples"] == saved["dataset"]["split_samples"]
        assert g["metrics"] == pytest.approx(alone["metrics"], rel=1e-5, abs=1e-6)
        assert saved["results"]["trajectory"]["slices"] == alone["results"]["trajectory"]["slices"]
        assert saved["model"]["group"] == loc and (tmp_path / "all" / "groups" / loc / "tables.md").is_file()
    with pytest.raises(ValueError, match=r"scene id 'DR_\w+@\d+' does not match '\^\(\.\+\)_x@'"):
        evaluate(eval_cfg(tmp_path / "bad", tmp_path / "data", *data, "evaluation.group_by='^(.+)_x@'"))
    with pytest.raises(ValueError, match="has no group"):
        evaluate(eval_cfg(tmp_path / "bad", tmp_path / "data", *data, "evaluation.group_by='^DR_'"))


def test_an_unseen_location_is_all_test_and_the_others_split_as_before():
    """Leave one location out (``data.source.unseen_locations``): every window of it is in the test split, none
    in train or val; the other locations keep the split they have without the option."""
    plain, lolo = InteractionSource(ROOT), InteractionSource(ROOT, unseen_locations=[FT])
    assert plain.scene_ids() == lolo.scene_ids()
    ft = [s for s in lolo.scene_ids() if s.startswith(FT)]
    assert ft and {lolo.official_split(s) for s in ft} == {"test"}
    assert {plain.official_split(s) for s in ft} != {"test"}             # the sample's one FT recording trains
    assert all(lolo.official_split(s) == plain.official_split(s) for s in lolo.scene_ids() if not s.startswith(FT))
    assert InteractionSource(ROOT, unseen_locations=FT).unseen_locations == (FT,)
    with user_error(r"data.source.unseen_locations: DR_X not among the locations read \(DR_DEU"):
        InteractionSource(ROOT, unseen_locations=["DR_X"])
    # split by scene (data.split.official=false) the source's split is not used: the location would be trained on
    from mtp.run.precheck import precheck

    over = ["data=interaction", f"data.root={ROOT}", f"+data.source.unseen_locations={FT}", "raster=debug"]
    precheck(compose("train", over))
    with user_error(rf"data.source.unseen_locations=\[{FT}\] needs data.split.official=true"):
        precheck(compose("train", [*over, "data.split.official=false"]))


def test_the_files_are_read_when_first_needed_not_when_the_source_is_built(monkeypatch):
    """Building the source (as check_config does) reads no track file and no map; the first question that needs
    them (scene_ids, accounting, load) reads each once."""
    import mtp.data.sources.interaction as mod

    reads = {"csv": 0, "map": 0}

    def counted(kind, fn):
        def read(*a, **k):
            reads[kind] += 1
            return fn(*a, **k)
        return read
    monkeypatch.setattr(mod, "_read_csv", counted("csv", mod._read_csv))
    monkeypatch.setattr(mod, "load_map", counted("map", mod.load_map))
    src = InteractionSource(str(ROOT))
    assert reads == {"csv": 0, "map": 0}
    ids = src.scene_ids()
    after = dict(reads)
    assert ids and after["csv"] > 0 and after["map"] > 0
    assert src.scene_ids() == ids and src.accounting()["found"] > 0 and reads == after     # read once


def test_the_layout_copies_the_locations_asked_for_and_reads_back_as_the_same_dataset(tmp_path):
    """``python -m mtp.data.sources.interaction_layout <release> <out> [LOCATION ...]``: the named locations'
    maps and track files, nothing else; a Git LFS pointer or an empty track file is left out and counted; the
    source reads the copy as it reads the release; a folder that holds something, a location the release lacks,
    or a folder that is no release is one line, and leaves no half-written folder behind."""
    from mtp.data.sources.interaction_layout import LFS_POINTER, layout, main

    locs = ("DR_USA_Roundabout_FT", "DR_DEU_Roundabout_OF")
    release = tmp_path / "clone"
    shutil.copytree(ROOT, release)
    (release / "recorded_trackfiles" / locs[0] / "vehicle_tracks_001.csv").write_bytes(LFS_POINTER + b"v1\n")
    res = layout(release, tmp_path / "out", locs)
    assert res["files"] == 4 and list(res["left_out"]) == [f"{locs[0]}/vehicle_tracks_001.csv"]
    assert sorted(p.name for p in (tmp_path / "out" / "recorded_trackfiles").iterdir()) == sorted(locs)
    assert sorted(p.name for p in (tmp_path / "out" / "maps").iterdir()) == sorted(f"{x}.osm" for x in locs)
    here, there = InteractionSource(str(ROOT), locations=list(locs)), InteractionSource(str(tmp_path / "out"))
    assert here.scene_ids() == there.scene_ids()
    sid = here.scene_ids()[0]
    assert np.array_equal(here.load(sid).tracks.position, there.load(sid).tracks.position, equal_nan=True)
    with pytest.raises(ValueError, match="exists and is not an empty folder"):
        layout(release, tmp_path / "out", locs)
    with pytest.raises(FileNotFoundError, match="no map or track folder for DR_USA_Intersection_GL"):
        layout(release, tmp_path / "out2", ("DR_USA_Intersection_GL",))
    with pytest.raises(SystemExit, match="not an INTERACTION DR release"):
        main([str(tmp_path), str(tmp_path / "out3")])
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(("out2", "out3"))]
    assert not (tmp_path / "out" / ".mtp-layout-in-progress").exists()
    (tmp_path / "mine.partial").mkdir()                     # a folder of the user's, named like the work folder
    with pytest.raises(ValueError, match="not a copy this command started"):
        layout(release, tmp_path / "mine", locs)
    assert (tmp_path / "mine.partial").is_dir()
