# @package _global_
# Table I row: MDN (Gaussian mixture), M = 2
defaults:
  - override /loss: mdn
modes: 2
label: MDN M=2
report: {order: 5, table2: false, figures: 0}
