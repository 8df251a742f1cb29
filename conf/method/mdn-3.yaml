# @package _global_
# Table I row: MDN (Gaussian mixture), M = 3
defaults:
  - override /loss: mdn
modes: 3
label: MDN M=3
report: {order: 6, table2: false, figures: 0}
