# The paper's Table I / II at the paper's settings (experiment=paper: 300x300 @ 0.2 m, MobileNet-v2,
# batch 64 per GPU, DDP over the node's GPUs), all 14 rows, each evaluated on the test split.
#   python src/train.py -cd sweeps -cn table1 [hydra/launcher=submitit_slurm ...]
defaults:
  - train
  - override /experiment: paper
  - _self_

test_after_fit: true

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.output_dir}/sweeps/table1
    subdir: ${hydra:runtime.choices.method}   # one folder per row
  sweeper:
    params:
      method: glob(*)
