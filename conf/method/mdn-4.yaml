# @package _global_
# Table I row: MDN (Gaussian mixture), M = 4
defaults:
  - override /loss: mdn
modes: 4
label: MDN M=4
report: {order: 7, table2: false, figures: 0}
