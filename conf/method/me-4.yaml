# @package _global_
# Table I row: ME (mixture of experts), M = 4
defaults:
  - override /loss: me
modes: 4
