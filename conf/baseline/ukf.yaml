# @package _global_
# The paper's UKF baseline: the tracker's state at t propagated with constant turn rate and
# acceleration (mtp.models.baselines.CTRA). No training, no checkpoint:
#   python src/eval.py baseline=ukf [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
defaults:
  - override /data: synthetic
  - override /raster: paper
baseline:
  _target_: mtp.models.baselines.CTRA
  horizon: ${horizon}
  dt: 0.1
  substeps: 10
label: UKF
