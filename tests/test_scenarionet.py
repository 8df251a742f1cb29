"""ScenarioNet reader on the shared nuScenes scenes: the restricted unpickler (a malicious pickle is
refused and runs nothing), tracks and map, heading conventions, left-hand traffic in Singapore, a
raster heading up, lane following refused for lack of successors, and precompute end to end."""
import pickle

import numpy as np
import pytest

from conftest import compose, sample_data
from mtp.data.raster import RasterConfig, SceneRasterizer
from mtp.data.sources.safe_pickle import UnsafePickle, load_data_pickle
from mtp.data.sources.scenarionet import ScenarioNetFormatError, ScenarioNetSource
from mtp.geometry import actor_from_world, transform_points, wrap_angle

ROOT = sample_data("nuscenes-scenarionet")
BOSTON, SINGAPORE = "sd_nuscenes_v1.0-mini_scene-0553", "sd_nuscenes_v1.0-mini_scene-0796"


@pytest.fixture(scope="module")
def source():
    return ScenarioNetSource(ROOT)


class _Boom:
    def __reduce__(self):
        import os
        return (os.system, ("touch PWNED_BY_PICKLE",))


def test_malicious_pickles_are_refused_and_nothing_runs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for i, payload in enumerate([{"tracks": _Boom()}, [_Boom()]]):
        bad = tmp_path / f"evil{i}.pkl"
        bad.write_bytes(pickle.dumps(payload))
        with pytest.raises(UnsafePickle, match=rf"{bad}: refused to load: the pickle asks for (posix|os|nt)\.system"):
            load_data_pickle(bad)
    import subprocess
    sub = tmp_path / "sub.pkl"
    sub.write_bytes(pickle.dumps(subprocess.Popen))          # a bare callable, not even called
    with pytest.raises(UnsafePickle, match="subprocess.Popen"):
        load_data_pickle(sub)
    assert not (tmp_path / "PWNED_BY_PICKLE").exists()
    (tmp_path / "junk.pkl").write_bytes(b"\x80\x04not a pickle")
    with pytest.raises(ValueError, match="junk.pkl: not a readable pickle"):
        load_data_pickle(tmp_path / "junk.pkl")
    ok = tmp_path / "ok.pkl"
    ok.write_bytes(pickle.dumps({"a": np.arange(3.0), "b": [1, (2, "x")]}))
    out = load_data_pickle(ok)
    assert np.array_equal(out["a"], [0, 1, 2]) and out["b"] == [1, (2, "x")]


def test_tracks_types_and_map(source):
    assert source.scene_ids() == sorted(["sd_nuscenes_v1.0-mini_scene-0553", "sd_nuscenes_v1.0-mini_scene-0757",
                                         SINGAPORE])
    counts = {}
    for sid in source.scene_ids():
        s = source.load(sid)
        counts[sid[-4:]] = (s.tracks.num_tracks, s.tracks.num_steps, len(s.map.lanes), len(s.map.road_lines))
        assert s.meta["dataset"] == "nuscenes" and s.tracks.ids[s.meta["ego_track"]] == "ego"
        assert s.current_step is None and not s.meta["lane_connectivity"] and not s.map.crosswalks
        assert len(s.map.drivable_areas) == len(s.map.lanes)          # the lane polygons
    assert counts == {"0553": (57, 201, 1103, 443), "0757": (30, 201, 358, 113), "0796": (52, 196, 416, 205)}


def test_heading_agrees_with_motion(source):
    s = source.load(BOSTON)
    tr = s.tracks
    step = np.diff(tr.position, axis=1)
    moving = tr.valid[:, 1:] & tr.valid[:, :-1] & (np.linalg.norm(step, axis=-1) > 0.3)   # > 3 m/s
    diff = wrap_angle(np.arctan2(step[..., 1], step[..., 0]) - tr.heading[:, :-1])
    assert moving.sum() > 300 and np.median(np.abs(diff[moving])) < np.radians(5)


def _opposite_lane_side(scene) -> list[float]:
    """For moving vehicles: the lateral position (actor frame, + left) of the nearest lane running the
    other way, within 2-8 m beside the actor."""
    tr, sides = scene.tracks, []
    segs = [(lane.centerline[:-1], lane.centerline[1:]) for lane in scene.map.lanes.values()]
    a = np.concatenate([x for x, _ in segs])
    b = np.concatenate([y for _, y in segs])
    mid, head = 0.5 * (a + b), np.arctan2(*(b - a).T[::-1])
    for i in range(tr.num_tracks):
        if tr.object_type[i] != "vehicle" or i == scene.meta["ego_track"]:
            continue
        for t in range(10, tr.num_steps - 1, 20):
            if not (tr.valid[i, t] and tr.valid[i, t + 1]) or np.linalg.norm(tr.velocity[i, t]) < 3:
                continue
            local = transform_points(actor_from_world(tr.position[i, t], tr.heading[i, t]), mid)
            opposite = np.abs(wrap_angle(head - tr.heading[i, t])) > np.radians(150)
            near = opposite & (np.abs(local[:, 0]) < 10) & (np.abs(local[:, 1]) > 2) & (np.abs(local[:, 1]) < 8)
            if near.any():
                sides.append(float(np.median(local[near, 1])))
    return sides


def test_left_hand_traffic_stays_on_the_left(source):
    """Boston drives on the right: oncoming lanes are on a vehicle's left (+y). Singapore drives on the
    left: oncoming lanes on its right. A mirrored frame would swap the two."""
    boston, singapore = _opposite_lane_side(source.load(BOSTON)), _opposite_lane_side(source.load(SINGAPORE))
    assert len(boston) >= 5 and len(singapore) >= 5
    assert np.mean(np.array(boston) > 0) > 0.8 and np.mean(np.array(singapore) < 0) > 0.8


def test_raster_heading_up(source):
    s = source.load(SINGAPORE)
    tr = s.tracks
    speed = np.linalg.norm(tr.velocity[:, 40], axis=-1)
    i = int(np.nanargmax(np.where(tr.valid[:, 40] & (np.array(tr.object_type) == "vehicle"), speed, -1)))
    img = SceneRasterizer(s, RasterConfig()).render(i, 40)
    assert np.all(img[225, 150] == 255)
    road = np.all(img == (70, 70, 70), axis=-1) | (img.max(-1) > 0)
    assert road[150:215, 145:155].mean() > 0.95                  # its lane, straight up ahead of it


def test_lane_following_refuses_a_map_without_successors(source):
    from mtp.data.lanes import LaneGraph, candidate_paths

    s = source.load(BOSTON)
    with pytest.raises(ValueError, match="lane following needs lane successors"):
        candidate_paths(LaneGraph(s.map), s.tracks.position[0, 50], 0.0, 5.0)


def test_bad_input(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        ScenarioNetSource(tmp_path / "nowhere")
    with pytest.raises(FileNotFoundError, match="no ScenarioNet scenario pickles"):
        ScenarioNetSource(tmp_path)
    (tmp_path / "x.pkl").write_bytes(pickle.dumps({"tracks": {}, "map_features": {}, "metadata": {}}))
    with pytest.raises(ScenarioNetFormatError, match="x.pkl: 'tracks' is empty"):
        ScenarioNetSource(tmp_path).load("x")
    (tmp_path / "x.pkl").write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ScenarioNetFormatError, match="not a ScenarioNet scenario"):
        ScenarioNetSource(tmp_path).load("x")


def test_precompute_on_scenarionet(tmp_path):
    from mtp.run.builders import ensure_dataset

    cfg = compose("precompute", [f"paths.data_dir={tmp_path}", "data=scenarionet", f"data.root={ROOT}",
                                 "raster=debug", "workers=1"])
    out = ensure_dataset(cfg, progress=False)
    import json
    m = json.loads((out / "manifest.json").read_text())
    assert m["scenes"]["used"] == 3 and sum(s["samples"] for s in m["splits"].values()) > 20


WAYMO_SD = sample_data("scenarionet-waymo")


def test_scenarionets_own_waymo_file_reads_in_its_right_handed_frame(tmp_path):
    """ScenarioNet's Waymo converter writes metadata.coordinate 'waymo' (MetaDrive's COORDINATE_WAYMO):
    WOMD's own right-handed frame. Read as it is: heading = atan2(v), and the opposite direction's lanes
    lie to the left of moving vehicles (right-hand traffic, a US scene). Every map feature type is
    either used or counted; a frame of another convention is refused in one line."""
    src = ScenarioNetSource(WAYMO_SD)
    s = src.load("sd_waymo_v1.2_eb4b91b10ca94ff2")
    tr = s.tracks
    assert (tr.num_tracks, tr.num_steps, s.current_step) == (45, 199, 0) and set(tr.object_type) == {"vehicle"}
    assert s.meta["coordinate"] == "waymo" and s.meta["dataset"] == "waymo" and tr.ids[s.meta["ego_track"]] == "51"
    # LANE_SURFACE_STREET 83 (5 of them a single point) + LANE_FREEWAY 24; ROAD_EDGE_BOUNDARY 30 +
    # ROAD_EDGE_MEDIAN 3; ROAD_LINE_* 53
    assert (len(s.map.lanes), len(s.map.road_edges), len(s.map.road_lines), len(s.map.crosswalks),
            len(s.map.stop_signs)) == (78 + 24, 33, 53, 5, 1)
    left_out = {"DRIVEWAY: not used": 9, "SPEED_BUMP: not used": 1, "LANE_SURFACE_STREET: fewer than 2 points": 5}
    assert s.meta["reader_dropped"] == {"map_features": left_out}
    assert s.meta["lane_connectivity"]
    speed = np.linalg.norm(tr.velocity, axis=-1)
    moving = tr.valid & (speed > 3.0)
    diff = wrap_angle(np.arctan2(tr.velocity[..., 1], tr.velocity[..., 0]) - tr.heading)[moving]
    assert np.abs(diff).mean() < 0.03
    pts = np.concatenate([ln.centerline[:-1] for ln in s.map.lanes.values()])
    dirs = np.concatenate([np.diff(ln.centerline, axis=0) for ln in s.map.lanes.values()])
    dirs /= np.maximum(np.linalg.norm(dirs, axis=1, keepdims=True), 1e-9)
    left = right = 0
    for n, t in zip(*np.nonzero(moving[:, ::10])):
        p, u = tr.position[n, t * 10], tr.velocity[n, t * 10] / speed[n, t * 10]
        rel = pts - p
        near = (np.linalg.norm(rel, axis=1) < 12) & (dirs @ u < -0.8)
        cross = u[0] * rel[near, 1] - u[1] * rel[near, 0]
        left, right = left + (cross > 0).sum(), right + (cross < 0).sum()
    assert left > 1000 and right < left / 100
    # precompute counts what the map left out, per type
    cfg = compose("precompute", ["data=scenarionet", f"data.root={WAYMO_SD}", "raster=debug",
                                 f"paths.data_dir={tmp_path}/data", "workers=1", "data.split.ratios=[1,0,0]"])
    from mtp.data.store import read_manifest
    from mtp.run.builders import ensure_dataset

    m = read_manifest(ensure_dataset(cfg, progress=False))
    assert m["dropped_elements"] == {"map_features": left_out}
    assert m["splits"]["train"]["samples"] > 0 and not m["skipped_scenes"]
    # an UNKNOWN feature and a one-point lane are counted; another frame convention is refused
    d = load_data_pickle(WAYMO_SD / "sd_waymo_v1.2_eb4b91b10ca94ff2.pkl")
    d["map_features"]["x1"] = {"type": "UNKNOWN", "polyline": np.zeros((3, 3))}
    d["map_features"]["x2"] = {"type": "LANE_SURFACE_STREET", "polyline": np.zeros((1, 3))}
    (tmp_path / "odd").mkdir()
    (tmp_path / "odd" / "a.pkl").write_bytes(pickle.dumps(d, protocol=4))
    odd = ScenarioNetSource(tmp_path / "odd").load("a")
    assert odd.meta["reader_dropped"]["map_features"] == {**left_out, "UNKNOWN: not used": 1,
                                                          "LANE_SURFACE_STREET: fewer than 2 points": 6}
    d["metadata"]["coordinate"] = "metadrive"
    (tmp_path / "odd" / "a.pkl").write_bytes(pickle.dumps(d, protocol=4))
    with pytest.raises(ScenarioNetFormatError, match=r"a.pkl: metadata.coordinate 'metadrive', expected one of "
                                                     r"right-handed, waymo"):
        ScenarioNetSource(tmp_path / "odd").load("a")
