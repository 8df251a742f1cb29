# @package _global_
# Table I row: MTP with the displacement distance, M = 4
defaults:
  - override /loss: mtp_disp
modes: 4
