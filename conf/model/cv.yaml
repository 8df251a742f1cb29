# Constant-velocity baseline, for eval.py (speed and heading at t held over the horizon):
#   python src/eval.py model=cv [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
defaults:
  - override /data@_global_.data: synthetic
  - override /raster@_global_.raster: paper
_target_: mtp.baselines.ConstantVelocity
horizon: ${horizon}
dt: 0.1
