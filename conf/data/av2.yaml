# Argoverse 2 Motion Forecasting: python src/precompute.py data=av2 data.root=<dir>
# <dir> holds train/ val/ test/ scenario folders, or scenario folders directly.
name: av2
root: ???
source:
  _target_: mtp.sources.av2.AV2Source
  root: ${data.root}
samples:
  history_steps: 10
  horizon: ${horizon}
  stride: 5
  at_current_step: true   # AV2's "now" is step 49 (5 s observed, 6 s future)
  actors: all             # all | scored | focal (AV2 object_category)
  actor_types: [vehicle, bus]
  require_full_future: true
  static_min_displacement_m: 2.0
  turn_threshold_deg: 30.0
  state_window: 5
split:
  ratios: [3, 1, 1]       # for scenarios outside official split folders
  seed: 0
  official: true          # train/ val/ test/ folders keep their split
lanes: null             # lane-following rasters: mtp.lanes.LaneConfig settings (experiment=lane_following)
store:
  codec: zlib
  scenes_per_shard: 64
  dir: null
loader:
  batch_size: 64
  num_workers: 2
  pin_memory: false
  seed: ${oc.select:seed,0}   # shuffling; follows the run seed
