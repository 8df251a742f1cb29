# @package _global_
# Table I row: MDN (Gaussian mixture), M = 2
defaults:
  - override /loss: mdn
modes: 2
