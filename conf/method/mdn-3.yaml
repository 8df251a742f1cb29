# @package _global_
# Table I row: MDN (Gaussian mixture), M = 3
defaults:
  - override /loss: mdn
modes: 3
