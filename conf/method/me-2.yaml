# @package _global_
# Table I row: ME (mixture of experts), M = 2
defaults:
  - override /loss: me
modes: 2
