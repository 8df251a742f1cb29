"""Waymo Open Motion reader on the shared Scenario file (Waymo's own test fixture): counts and types,
scored actors, lane successors, heading conventions, traffic lights, a raster, and corrupt input."""
import shutil

import numpy as np
import pytest

from conftest import sample_data
from mtp.data.raster import LIGHT_RGB, RasterConfig, SceneRasterizer
from mtp.data.scene import LIGHT_STOP
from mtp.data.sources.tfrecord import TFRecordError, masked_crc, record_offsets
from mtp.data.sources.waymo import WaymoFormatError, WaymoSource

WOMD = sample_data("womd")
SCENARIO = WOMD / "motion_data_one_scenario.tfrecord"
EXAMPLE = WOMD / "motion_data_one_example.tfrecord"


@pytest.fixture(scope="module")
def scene():
    src = WaymoSource(SCENARIO)
    return src.load(src.scene_ids()[0])


def test_tracks_types_scored_actors_and_timing(scene):
    tr = scene.tracks
    assert scene.meta["scenario_id"] == "637f20cafde22ff8" and scene.id == "motion_data_one_scenario.tfrecord@0"
    assert (tr.num_tracks, tr.num_steps, scene.current_step, scene.dt) == (83, 91, 10, 0.1)
    assert [tr.object_type.count(t) for t in ("vehicle", "pedestrian", "cyclist")] == [70, 10, 3]
    assert (tr.category == 2).sum() == 3 and scene.meta["scored_tracks"] == [tr.ids[i] for i in
                                                                             np.flatnonzero(tr.category == 2)]
    assert scene.meta["ego_track"] == 82 and scene.focal_track is None and scene.meta["has_future"]
    assert np.all(tr.size[np.array(tr.object_type) == "vehicle", 0] > 2.5)      # vehicle boxes: metres long


def test_heading_agrees_with_velocity(scene):
    tr = scene.tracks
    speed = np.linalg.norm(tr.velocity, axis=-1)
    moving = tr.valid & (speed > 2.0)
    diff = np.angle(np.exp(1j * (np.arctan2(tr.velocity[..., 1], tr.velocity[..., 0]) - tr.heading)))
    assert moving.sum() > 500 and np.median(np.abs(diff[moving])) < np.radians(2)


def test_map_lanes_successors_and_features(scene):
    m = scene.map
    assert len(m.lanes) >= 195 and len(m.crosswalks) == 4 and len(m.road_edges) == 28 and len(m.road_lines) == 59
    assert m.stop_signs.shape == (8, 2) and len(m.drivable_areas) > 150
    lane = m.lanes[154]
    assert lane.successors == (158,) and 154 in m.lanes[158].predecessors
    # a successor starts where its lane ends
    joins = [np.linalg.norm(ln.centerline[-1] - m.lanes[s].centerline[0]) for ln in m.lanes.values()
             for s in ln.successors if s in m.lanes]
    assert len(joins) > 100 and np.median(joins) < 0.5


def test_traffic_lights_per_step_and_the_raster_option(scene):
    lights = scene.traffic_lights
    assert lights.state.shape == (91, len(lights.lane_ids)) and 443 in lights.lane_ids
    assert lights.state[10, list(lights.lane_ids).index(443)] == LIGHT_STOP        # LANE_STATE_STOP at now
    ego, t = scene.meta["ego_track"], scene.current_step
    plain = SceneRasterizer(scene, RasterConfig()).render(ego, t)
    lit = SceneRasterizer(scene, RasterConfig(traffic_lights=True)).render(ego, t)
    red = np.all(lit == LIGHT_RGB[LIGHT_STOP], axis=-1)
    assert red.sum() > 20 and not np.all(plain == LIGHT_RGB[LIGHT_STOP], axis=-1).any()
    assert np.array_equal(plain[~red], lit[~red]) or (plain != lit).any(-1).sum() < 4 * red.sum()


def test_raster_heading_up(scene):
    """The fastest scored vehicle at t, drawn heading up: white at its place, its road straight up ahead."""
    tr = scene.tracks
    scored = [i for i in np.flatnonzero(tr.category == 2) if tr.valid[i, 10] and tr.object_type[i] == "vehicle"]
    i = max(scored, key=lambda k: np.linalg.norm(tr.velocity[k, 10]))
    img = SceneRasterizer(scene, RasterConfig()).render(int(i), 10)
    assert np.all(img[225, 150] == 255)
    road = np.all(img == (70, 70, 70), axis=-1) | (img.max(-1) > 0)
    assert road[100:200, 140:160].mean() > 0.95 and road[100:200, :40].mean() < 0.9


def test_corrupt_and_foreign_files_are_refused_with_the_file_named(tmp_path):
    data = SCENARIO.read_bytes()
    cut = tmp_path / "truncated.tfrecord"
    cut.write_bytes(data[:len(data) // 2])
    with pytest.raises(TFRecordError, match=f"{cut}: truncated record 0"):
        record_offsets(cut)
    flipped = tmp_path / "flipped.tfrecord"
    b = bytearray(data)
    b[5000] ^= 0x40
    flipped.write_bytes(bytes(b))
    src = WaymoSource(flipped)
    with pytest.raises(TFRecordError, match=f"{flipped}: record 0: bad data CRC"):
        src.load(src.scene_ids()[0])
    with pytest.raises(WaymoFormatError, match="not a WOMD Scenario proto.*tf.Example format is not supported"):
        s = WaymoSource(EXAMPLE)
        s.load(s.scene_ids()[0])
    assert masked_crc(b"") == 0xA282EAD8      # TensorFlow's mask of CRC32C("") = 0
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no WOMD TFRecord files"):
        WaymoSource(tmp_path / "empty")
    other = tmp_path / "folder"
    other.mkdir()
    (other / "x.tfrecord").write_bytes(b"not a tfrecord at all")
    with pytest.raises(FileNotFoundError, match="no readable WOMD scenario.*bad length CRC|truncated"):
        WaymoSource(other)


def test_official_split_folders(tmp_path):
    for split in ("training", "testing"):
        (tmp_path / split).mkdir()
        shutil.copy(SCENARIO, tmp_path / split / f"{split}.tfrecord-00000-of-00001")
    src = WaymoSource(tmp_path)
    assert [src.official_split(s) for s in src.scene_ids()] == ["test", "train"]
