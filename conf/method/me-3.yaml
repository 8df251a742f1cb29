# @package _global_
# Table I row: ME (mixture of experts), M = 3
defaults:
  - override /loss: me
modes: 3
label: ME M=3
report: {order: 3, table2: false, figures: 0}
