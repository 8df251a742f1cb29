# The cross-dataset matrix (docs/RESULTS.md, "Cross-dataset matrix"): one row per training source or
# mix, each trained with the cpu_small preset and evaluated on every source's test split, with the
# UKF and CV rows beside them; then the matrix report:
#   python src/train.py -cd sweeps -cn cross_dataset
#   python src/report.py outputs/sweeps/cross_dataset --matrix
# The real sources are read from paths.datasets.* (the sample files by default; on a cluster point
# them at the full datasets and take every row, waymo included: '+train_on=glob(*)', with
# hydra/launcher=slurm_ddp as for Table I). The waymo row is left out here: the one WOMD sample
# scenario has no validation split to train against.
defaults:
  - train
  - override /experiment: cpu_small
  - override /data: mix_all
  - _self_

test_after_fit: true
data:
  epoch_samples: 3200     # 100 steps at batch 32 per epoch, whatever the row trains on (validation every 100)
trainer:
  max_epochs: 6

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.output_dir}/sweeps/cross_dataset   # fixed: a re-launch finds and skips finished rows
    subdir: ${hydra:runtime.choices.train_on}
  sweeper:
    params:
      +train_on: glob(*,exclude=waymo)
