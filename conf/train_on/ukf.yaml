# @package _global_
# A row of the cross-dataset matrix: the UKF baseline (nothing to train), evaluated on every source.
defaults:
  - override /baseline: ukf
modes: 1
label: UKF
report: {order: 0, table2: false, figures: 0}
