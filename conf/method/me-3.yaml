# @package _global_
# Table I row: ME (mixture of experts), M = 3
defaults:
  - override /loss: me
modes: 3
