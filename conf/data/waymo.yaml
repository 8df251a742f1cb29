# Waymo Open Motion Dataset (Scenario protos): python src/precompute.py data=waymo data.root=<dir>
# <dir>: {training,validation,testing}/*.tfrecord* (also under scenario/), a folder of TFRecord files or one file.
# 91 steps at 10 Hz, now = step 10 (1.1 s of history, 8 s of future): samples are cut at "now" with the
# config's history_steps (10) and horizon (60 by default: 6 of the 8 s). Read without TensorFlow
# (pip install -e '.[waymo]': protobuf and google-crc32c).
defaults:
  - _base
  - _self_
name: waymo
root: ???
source:
  _target_: mtp.data.sources.waymo.WaymoSource
  root: ${..root}   # relative: the same config works as data and as data.sources.<name>
samples:
  actors: all             # all | scored (tracks_to_predict); WOMD has no single focal track
split:
  official: true          # training/ validation/ testing/ folders keep their split; other files: by scene id
store:
  scenes_per_shard: 32
