# Issue 15: the raster resolution of the CPU preset (128 px at 0.47 m/px) against the paper's
# (300 px at 0.2 m/px, the same 60 m view), with today's defaults (the state unscaled), on a small run:
# the CPU sweep's STP row (M = 1, 2 epochs of cpu_small) on the first 20 of the 60 scenes, seed 0
# (300 px costs ~5x the compute of 128 px). conf/ablation/{both_small,fine_small}.yaml; results in
# docs/RESULTS.md "The 1-second gap".
#   python src/train.py -cd sweeps -cn resolution_small
#   python src/report.py outputs/sweeps/resolution_small
defaults:
  - table1_cpu_seeds
  - _self_
  - ablation: null

hydra:
  sweep:
    dir: ${paths.output_dir}/sweeps/resolution_small
    subdir: ${hydra:runtime.choices.ablation}-m${modes}-seed${seed}
  sweeper:
    params:
      method: stp
      ablation: both_small,fine_small
      seed: 0
