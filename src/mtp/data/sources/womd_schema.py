"""A trimmed ``waymo.open_dataset.Scenario`` schema, built in code (no ``protoc``, no TensorFlow).

Field numbers and types are those of ``src/waymo_open_dataset/protos/scenario.proto`` and
``map.proto`` in ``waymo-research/waymo-open-dataset`` (Apache-2.0; read at commits 508fb261 and
9d0be7c4). Only what the reader uses is declared: the parser skips every other field (lidar, camera
tokens, lane neighbours). Enums are declared as ``int32`` (the same varint on
the wire); ``MapFeature``'s ``oneof`` as plain optional fields (the reader asks ``HasField``).
"""
from __future__ import annotations

from functools import lru_cache

from google.protobuf import descriptor_pb2, descriptor_pool

F = descriptor_pb2.FieldDescriptorProto
DOUBLE, FLOAT, INT64, INT32, BOOL, STRING, MESSAGE = (F.TYPE_DOUBLE, F.TYPE_FLOAT, F.TYPE_INT64, F.TYPE_INT32,
                                                      F.TYPE_BOOL, F.TYPE_STRING, F.TYPE_MESSAGE)
OPT, REP = F.LABEL_OPTIONAL, F.LABEL_REPEATED
PACKAGE = "waymo.open_dataset"

# message -> [(field, number, type, label, message type)]
SCHEMA = {
    "MapPoint": [("x", 1, DOUBLE, OPT, None), ("y", 2, DOUBLE, OPT, None), ("z", 3, DOUBLE, OPT, None)],
    "ObjectState": [("center_x", 2, DOUBLE, OPT, None), ("center_y", 3, DOUBLE, OPT, None),
                    ("center_z", 4, DOUBLE, OPT, None), ("length", 5, FLOAT, OPT, None),
                    ("width", 6, FLOAT, OPT, None), ("height", 7, FLOAT, OPT, None),
                    ("heading", 8, FLOAT, OPT, None), ("velocity_x", 9, FLOAT, OPT, None),
                    ("velocity_y", 10, FLOAT, OPT, None), ("valid", 11, BOOL, OPT, None)],
    "Track": [("id", 1, INT32, OPT, None), ("object_type", 2, INT32, OPT, None),
              ("states", 3, MESSAGE, REP, "ObjectState")],
    "TrafficSignalLaneState": [("lane", 1, INT64, OPT, None), ("state", 2, INT32, OPT, None),
                               ("stop_point", 3, MESSAGE, OPT, "MapPoint")],
    "DynamicMapState": [("lane_states", 1, MESSAGE, REP, "TrafficSignalLaneState")],
    "RequiredPrediction": [("track_index", 1, INT32, OPT, None), ("difficulty", 2, INT32, OPT, None)],
    "BoundarySegment": [("lane_start_index", 1, INT32, OPT, None), ("lane_end_index", 2, INT32, OPT, None),
                        ("boundary_feature_id", 3, INT64, OPT, None), ("boundary_type", 4, INT32, OPT, None)],
    "LaneCenter": [("speed_limit_mph", 1, DOUBLE, OPT, None), ("type", 2, INT32, OPT, None),
                   ("interpolating", 3, BOOL, OPT, None), ("polyline", 8, MESSAGE, REP, "MapPoint"),
                   ("entry_lanes", 9, INT64, REP, None), ("exit_lanes", 10, INT64, REP, None),
                   ("left_boundaries", 13, MESSAGE, REP, "BoundarySegment"),
                   ("right_boundaries", 14, MESSAGE, REP, "BoundarySegment")],
    "RoadEdge": [("type", 1, INT32, OPT, None), ("polyline", 2, MESSAGE, REP, "MapPoint")],
    "RoadLine": [("type", 1, INT32, OPT, None), ("polyline", 2, MESSAGE, REP, "MapPoint")],
    "StopSign": [("lane", 1, INT64, REP, None), ("position", 2, MESSAGE, OPT, "MapPoint")],
    "Crosswalk": [("polygon", 1, MESSAGE, REP, "MapPoint")],
    "SpeedBump": [("polygon", 1, MESSAGE, REP, "MapPoint")],
    "Driveway": [("polygon", 1, MESSAGE, REP, "MapPoint")],
    "MapFeature": [("id", 1, INT64, OPT, None), ("lane", 3, MESSAGE, OPT, "LaneCenter"),
                   ("road_line", 4, MESSAGE, OPT, "RoadLine"), ("road_edge", 5, MESSAGE, OPT, "RoadEdge"),
                   ("stop_sign", 7, MESSAGE, OPT, "StopSign"), ("crosswalk", 8, MESSAGE, OPT, "Crosswalk"),
                   ("speed_bump", 9, MESSAGE, OPT, "SpeedBump"), ("driveway", 10, MESSAGE, OPT, "Driveway")],
    "Scenario": [("timestamps_seconds", 1, DOUBLE, REP, None), ("tracks", 2, MESSAGE, REP, "Track"),
                 ("objects_of_interest", 4, INT32, REP, None), ("scenario_id", 5, STRING, OPT, None),
                 ("sdc_track_index", 6, INT32, OPT, None),
                 ("dynamic_map_states", 7, MESSAGE, REP, "DynamicMapState"),
                 ("map_features", 8, MESSAGE, REP, "MapFeature"), ("current_time_index", 10, INT32, OPT, None),
                 ("tracks_to_predict", 11, MESSAGE, REP, "RequiredPrediction")],
}

# Enum values used by the reader (scenario.proto / map.proto).
TYPE_VEHICLE, TYPE_PEDESTRIAN, TYPE_CYCLIST, TYPE_OTHER = 1, 2, 3, 4
LANE_TYPE_BIKE = 3
LANE_STATE_STOP = (1, 4, 7)          # ARROW_STOP, STOP, FLASHING_STOP
LANE_STATE_CAUTION = (2, 5, 8)       # ARROW_CAUTION, CAUTION, FLASHING_CAUTION
LANE_STATE_GO = (3, 6)               # ARROW_GO, GO


@lru_cache(maxsize=1)
def scenario_class():
    """The message class of ``waymo.open_dataset.Scenario`` (in a private descriptor pool)."""
    fdp = descriptor_pb2.FileDescriptorProto(name="mtp/womd_scenario_trimmed.proto", package=PACKAGE,
                                             syntax="proto2")
    for name, fields in SCHEMA.items():
        msg = fdp.message_type.add(name=name)
        for fname, number, ftype, label, type_name in fields:
            f = msg.field.add(name=fname, number=number, type=ftype, label=label)
            if type_name:
                f.type_name = f".{PACKAGE}.{type_name}"
    pool = descriptor_pool.DescriptorPool()
    pool.Add(fdp)
    desc = pool.FindMessageTypeByName(f"{PACKAGE}.Scenario")
    try:
        from google.protobuf.message_factory import GetMessageClass
    except ImportError:   # protobuf < 4.22
        from google.protobuf.message_factory import MessageFactory

        return MessageFactory(pool).GetPrototype(desc)
    return GetMessageClass(desc)
