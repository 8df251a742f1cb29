# @package _global_
# Table I row: MTP with the angle distance, M = 2
defaults:
  - override /loss: mtp_angle
modes: 2
