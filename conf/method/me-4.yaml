# @package _global_
# Table I row: ME (mixture of experts), M = 4
defaults:
  - override /loss: me
modes: 4
label: ME M=4
report: {order: 4, table2: false, figures: 0}
