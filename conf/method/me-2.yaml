# @package _global_
# Table I row: ME (mixture of experts), M = 2
defaults:
  - override /loss: me
modes: 2
label: ME M=2
report: {order: 2, table2: false, figures: 0}
