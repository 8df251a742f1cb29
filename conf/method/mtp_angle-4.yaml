# @package _global_
# Table I row: MTP with the angle distance, M = 4
defaults:
  - override /loss: mtp_angle
modes: 4
