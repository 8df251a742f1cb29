# @package _global_
# Constant-velocity baseline (speed and heading at t held over the horizon):
#   python src/eval.py baseline=cv [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
defaults:
  - override /data: synthetic
  - override /raster: paper
baseline:
  _target_: mtp.models.baselines.ConstantVelocity
  horizon: ${horizon}
  dt: 0.1
label: CV
