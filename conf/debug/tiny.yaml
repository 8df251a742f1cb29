# @package _global_
# The tiny preset the tests compose, and a smoke test by hand (python src/train.py debug=tiny
# trainer.max_steps=20). It applies last, on top of any experiment (experiment=lane_following
# debug=tiny): the debug world (data/debug.yaml: 5 scenes of 3x3-intersection towns, 9 s; an
# experiment's data.max_scenes caps it further), 64x64 rasters with the paper's 60 m view
# (raster/debug.yaml), a three-conv backbone, fp32 on the CPU, one process everywhere.
defaults:
  - override /data: debug
  - override /raster: debug
  - override /backbone: tiny_cnn
  - override /trainer: cpu
data:                 # what experiments set on the loader is set back
  loader:
    batch_size: 8
    num_workers: 0
model:
  head:
    hidden: [32]
  channels_last: false
trainer:
  precision: 32-true
  enable_progress_bar: false
  enable_model_summary: false
evaluation:
  num_workers: 0
  progress: false
  report:
    world: false      # the results page's map pictures (0.2 s each: docs/BENCHMARKS.md): the tests' trainings skip them
workers: 1
