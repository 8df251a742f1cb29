# @package _global_
# Table I row: MTP with the displacement distance, M = 2
defaults:
  - override /loss: mtp_disp
modes: 2
label: MTP-disp M=2
report: {order: 8, table2: true, figures: 1}
