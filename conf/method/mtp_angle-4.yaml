# @package _global_
# Table I row: MTP with the angle distance, M = 4
defaults:
  - override /loss: mtp_angle
modes: 4
label: MTP-angle M=4
report: {order: 13, table2: true, figures: 2}
