# @package _global_
# Table I row: MTP with the displacement distance, M = 3
defaults:
  - override /loss: mtp_disp
modes: 3
label: MTP-disp M=3
report: {order: 9, table2: true, figures: 1}
