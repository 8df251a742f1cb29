# The built-in synthetic world (src/mtp/sources/): a random town per scene, simulated traffic,
# noisy observations and a tracker. Scene i depends only on (seed, i).
name: synthetic
source:
  _target_: mtp.sources.synthetic.SyntheticSource
  num_scenes: 200       # ~130k samples; about 2 min to precompute on 2 cores
  seed: 0              # dataset seed: scene i depends on (seed, i)
  duration_s: 16.0      # recorded per scene (160 steps)
  warmup_s: 10.0
  grid: [4, 4]          # intersections per town
  block_m: [70.0, 110.0]
  drop_street_prob: 0.15  # 4-way intersections turned into T-junctions
  crosswalk_prob: 0.7
  traffic:
    vehicles_per_km: 12.0
    maneuver_probs: [0.25, 0.5, 0.25]   # left, straight, right at each intersection
    decision_distance_m: 40.0
    desired_speed_mps: [11.0, 2.5]
    lateral_accel_mps2: [1.8, 3.2]
    stop_sign_fraction: 0.3
  tracker:
    pos_noise_m: 0.1
    heading_noise_rad: 0.03
samples:
  history_steps: 10     # 1 s of past positions
  horizon: ${horizon}
  stride: 5             # one sample every 0.5 s per actor
  at_current_step: true # sources with a fixed "now" (AV2) cut only there
  actors: all           # all | scored | focal
  actor_types: [vehicle, bus]
  require_full_future: true
  static_min_displacement_m: 2.0
  turn_threshold_deg: 30.0
  state_window: 5       # steps for acceleration / heading-rate differences
split:
  ratios: [3, 1, 1]     # train : val : test, by scene
  seed: 0
  official: false
lanes: null             # lane-following rasters: mtp.lanes.LaneConfig settings (experiment=lane_following)
store:
  codec: zlib           # raw | zlib | png (all lossless)
  scenes_per_shard: 2
  dir: null             # default: ${paths.data_dir}/shards/<name>-<config hash>
loader:
  batch_size: 64
  num_workers: 2
  pin_memory: false
  seed: ${oc.select:seed,0}   # shuffling; follows the run seed
