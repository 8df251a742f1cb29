# The paper's UKF baseline, for eval.py: the tracker's state at t propagated with constant turn
# rate and acceleration (mtp.baselines.kinematic). No training, no checkpoint:
#   python src/eval.py model=ukf [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
defaults:
  - override /data@_global_.data: synthetic
  - override /raster@_global_.raster: paper
_target_: mtp.baselines.CTRA
horizon: ${horizon}
dt: 0.1
substeps: 10
