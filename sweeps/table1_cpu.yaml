# The paper's Table I (and Table II, its maneuver slices) on the built-in world, sized for a
# 2-core CPU: all 14 rows (UKF, STP, {ME, MDN, MTP-disp, MTP-angle} x M = 2, 3, 4), each trained
# with the cpu_small preset for 2 epochs and evaluated on the test split. See sweeps/README.md.
#   python src/train.py -cd sweeps -cn table1_cpu
defaults:
  - train
  - override /experiment: cpu_small
  - _self_

test_after_fit: true
trainer:
  max_epochs: 2

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.output_dir}/sweeps/table1_cpu   # fixed: a re-launch finds and skips finished runs
    subdir: ${hydra:runtime.choices.method}   # one folder per row
  sweeper:
    params:
      method: glob(*)
