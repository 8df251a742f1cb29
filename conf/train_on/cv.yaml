# @package _global_
# A row of the cross-dataset matrix: the CV baseline (nothing to train), evaluated on every source.
defaults:
  - override /baseline: cv
modes: 1
label: CV
report: {order: 0, table2: false, figures: 0}
