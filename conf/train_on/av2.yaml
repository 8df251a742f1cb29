# @package _global_
# A row of the cross-dataset matrix (sweeps/cross_dataset.yaml): trained on av2 alone, evaluated on every source.
data:
  train_on: [av2]
label: trained on av2
