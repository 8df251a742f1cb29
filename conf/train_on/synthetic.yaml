# @package _global_
# A row of the cross-dataset matrix (sweeps/cross_dataset.yaml): trained on synthetic alone, evaluated on every source.
data:
  train_on: [synthetic]
label: trained on synthetic
