# @package _global_
# A row of the cross-dataset matrix (sweeps/cross_dataset.yaml): trained on waymo alone, evaluated on every source.
data:
  train_on: [waymo]
label: trained on waymo
