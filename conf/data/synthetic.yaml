# The built-in synthetic world (src/mtp/data/sources/): a random town per scene, simulated traffic,
# noisy observations and a tracker. Scene i depends only on (seed, i).
defaults:
  - _base
  - _self_
name: synthetic
source:
  _target_: mtp.data.sources.synthetic.SyntheticSource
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
