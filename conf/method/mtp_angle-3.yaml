# @package _global_
# Table I row: MTP with the angle distance, M = 3
defaults:
  - override /loss: mtp_angle
modes: 3
label: MTP-angle M=3
report: {order: 12, table2: true, figures: 2}
