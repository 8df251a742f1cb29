# @package _global_
# Table I row: MDN (Gaussian mixture), M = 4
defaults:
  - override /loss: mdn
modes: 4
