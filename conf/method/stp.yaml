# @package _global_
# Table I row: the single-trajectory predictor (M = 1; every loss is the same there up to MDN's
# variances, so it trains with the MTP loss, which is plain ADE at M = 1)
defaults:
  - override /loss: mtp_disp
modes: 1
label: STP
report: {order: 1, table2: false, figures: 2}
