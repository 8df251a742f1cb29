# @package _global_
# Table I row: MTP with the angle distance, M = 2
defaults:
  - override /loss: mtp_angle
modes: 2
label: MTP-angle M=2
report: {order: 11, table2: true, figures: 2}
