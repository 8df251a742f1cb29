# @package _global_
# Issue 25 (open): a model trained on the built-in world only, for real driving it never saw.
#   python src/train.py experiment=real_transfer
# 3 epochs of 2,551 steps: ~2.3 min each at 18.5 steps/s plus validation on the 2-core Intel Xeon @ 2.00GHz
# (no native bf16: fp32), and ~5 min to precompute its world the first time (measured 2026-12-18 on the last
# epoch of its no-acceleration variant, the same model and steps; wall times in docs/RESULTS.md).
# What the measurements of docs/RESULTS.md ("A model of ours on real driving") chose, one change at a time:
# - the CV prior (the modes are offsets from the constant-velocity rollout);
# - the state alone (model.inputs=[state]): the raster of a synthetic town is what does not transfer
#   (with it the cross-track error on the real samples was 4-8x CV's: real maps have several lanes per
#   direction, parked cars and dense traffic, which the built-in world never draws);
# - a built-in world calibrated toward the real sources' motion statistics (benchmarks/domain_gap.py):
#   longer blocks, fewer turns and stop signs, denser traffic, a wider spread of desired speeds, and the
#   tracker's jitter of the real tracks (0.01-0.03 m/step^2, the built-in default ~0.09).
# Not reached yet: it beats CV at 6 s on the Argoverse 2 samples, not on the WOMD and nuScenes ones, where
# the acceleration in the state is what it loses on (measured: without it, close to CV there).
defaults:
  - cpu_small
  - _self_
model:
  kinematic_prior: cv
  inputs: [state]
data:
  source:
    block_m: [120.0, 200.0]
    tracker:
      pos_noise_m: 0.03
      heading_noise_rad: 0.01
    traffic:
      vehicles_per_km: 20.0
      maneuver_probs: [0.1, 0.8, 0.1]
      stop_sign_fraction: 0.1
      desired_speed_mps: [9.0, 4.0]
