# @package _global_
# Table I row: MTP with the displacement distance, M = 4
defaults:
  - override /loss: mtp_disp
modes: 4
label: MTP-disp M=4
report: {order: 10, table2: true, figures: 1}
