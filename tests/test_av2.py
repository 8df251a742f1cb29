import shutil

import numpy as np
import pytest

from mtp.data.samples import SampleConfig, cut_samples
from mtp.data.sources.av2 import AV2FormatError, AV2Source, load_map, load_tracks

TEST_SPLIT = "0a0af725-fbc3-41de-b969-3be718f694e2"
FIXTURE = "0a1e6f0a-1817-4a98-b02e-db8c9327d151"


def test_reads_every_scenario_with_map(av2_dir):
    src = AV2Source(av2_dir)
    assert len(src.scene_ids()) == 4
    for sid in src.scene_ids():
        scene = src.load(sid)
        tr = scene.tracks
        assert tr.num_steps == 110 and scene.current_step == 49
        assert scene.focal_track is not None and tr.valid[scene.focal_track, 49]
        assert len(scene.map.lanes) > 40 and scene.map.drivable_areas
        assert np.isfinite(tr.position[tr.valid]).all()
    fixture = src.load(FIXTURE)
    assert fixture.tracks.num_tracks == 58  # as counted in SOURCE.md
    assert any(s for s in fixture.map.lanes.values() if s.successors and s.is_intersection)


def test_test_split_has_no_future_and_yields_no_samples(av2_dir):
    scene = AV2Source(av2_dir).load(TEST_SPLIT)
    assert scene.meta["has_future"] is False
    assert not scene.tracks.valid[:, 50:].any()
    for actors in ("focal", "scored", "all"):
        assert len(cut_samples(scene, SampleConfig(actors=actors))["t"]) == 0


def test_actor_selection(av2_dir):
    scene = AV2Source(av2_dir).load("00a0ec58-1fb9-4a2b-bfd7-f4e5da7a9eff")
    focal = cut_samples(scene, SampleConfig(actors="focal"))
    scored = cut_samples(scene, SampleConfig(actors="scored"))
    every = cut_samples(scene, SampleConfig(actors="all"))
    assert list(focal["track_index"]) == [scene.focal_track]
    assert set(focal["track_index"]) <= set(scored["track_index"]) <= set(every["track_index"])
    assert (every["t"] == 49).all() and every["future_valid"].all()
    # Ground truth in the actor frame: the focal actor drives forward (+x) at ~8 m/s.
    assert focal["future"][0, 9, 0] == pytest.approx(8.0, abs=1.5) and abs(focal["future"][0, 9, 1]) < 1.0


def test_official_layout_keeps_splits(av2_dir, tmp_path):
    for split, sid in (("train", FIXTURE), ("test", TEST_SPLIT)):
        shutil.copytree(av2_dir / sid, tmp_path / split / sid)
    src = AV2Source(tmp_path)
    assert src.official_split(FIXTURE) == "train" and src.official_split(TEST_SPLIT) == "test"


def test_bad_files_are_named(av2_dir, tmp_path):
    bad = tmp_path / "scenario_x.parquet"
    bad.write_bytes(b"PAR1 not really")
    with pytest.raises(AV2FormatError, match="scenario_x.parquet"):
        load_tracks(bad)
    m = tmp_path / "map.json"
    m.write_text('{"lane_segments": {}}')
    with pytest.raises(AV2FormatError, match="missing key 'drivable_areas'"):
        load_map(m)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        AV2Source(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="no AV2 scenarios"):
        AV2Source(tmp_path)


def test_centerline_from_boundaries_by_hand():
    from mtp.data.sources.av2 import centerline_from_boundaries

    # a straight 2 m-wide lane; the left boundary has uneven points and a repeated one
    left = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 1.0], [9.0, 1.0]])
    right = np.array([[0.0, -1.0], [9.0, -1.0]])
    c = centerline_from_boundaries(left, right, n=4)
    assert np.allclose(c, [[0, 0], [3, 0], [6, 0], [9, 0]])
    # a cul-de-sac: one boundary is a single point, the centre pivots round it
    c = centerline_from_boundaries(np.array([[0.0, 0.0]]), np.array([[2.0, 0.0], [2.0, 2.0], [0.0, 2.0]]))
    assert np.allclose(c, [[1, 0], [1, 1], [0, 1]])


def test_maps_without_stored_centerlines_get_them_from_the_boundaries(av2_dir, tmp_path):
    """Sensor / Lidar / TbV map files store no centerline: computed as av2 does, within a few
    decimetres of the ones the forecasting files store, and the scenario loads and renders."""
    import json

    from mtp.data.raster import RasterConfig, SceneRasterizer

    shutil.copytree(av2_dir / FIXTURE, tmp_path / FIXTURE)
    path = tmp_path / FIXTURE / f"log_map_archive_{FIXTURE}.json"
    raw = json.loads(path.read_text())
    for ls in raw["lane_segments"].values():
        del ls["centerline"]
    path.write_text(json.dumps(raw))
    stored, computed = load_map(av2_dir / FIXTURE / f"log_map_archive_{FIXTURE}.json"), load_map(path)
    assert stored.lanes.keys() == computed.lanes.keys()
    gaps = []
    for lid, lane in stored.lanes.items():
        c = computed.lanes[lid].centerline
        assert c.shape == (10, 2)
        assert np.allclose(c[[0, -1]], lane.centerline[[0, -1]], atol=0.5)       # same ends, same direction
        dense = c[:-1, None] + np.linspace(0, 1, 50)[None, :, None] * np.diff(c, axis=0)[:, None]  # the polyline
        gaps.append(np.min(np.linalg.norm(lane.centerline[:, None] - dense.reshape(1, -1, 2), axis=-1), axis=1).max())
    assert np.median(gaps) < 0.1 and np.max(gaps) < 0.5
    scene = AV2Source(tmp_path).load(FIXTURE)
    img = SceneRasterizer(scene, RasterConfig()).render(scene.focal_track, 49)
    assert img.any()
    del raw["lane_segments"][next(iter(raw["lane_segments"]))]["left_lane_boundary"]
    path.write_text(json.dumps(raw))
    with pytest.raises(AV2FormatError, match="missing 'left_lane_boundary'"):
        load_map(path)
