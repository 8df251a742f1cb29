# The tests' tiny world (debug=tiny): the synthetic world with 5 scenes of 3x3-intersection
# towns, 9 s each, one loader process.
defaults:
  - synthetic
  - _self_
source:
  num_scenes: 5
  seed: 3
  duration_s: 9.0
  warmup_s: 6.0
  grid: [3, 3]
split:
  seed: 4             # the split hash gives these 5 scenes 3 / 1 / 1 (seed 0 puts all 5 in train)
strict: true          # tests: a skipped scene is a failure, never a silent loss
loader:
  batch_size: 8
  num_workers: 0
