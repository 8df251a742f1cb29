# @package _global_
# Table I row: the UKF baseline (the tracker's state propagated with CTRA); nothing to train,
# train.py evaluates it on the run's test split
defaults:
  - override /baseline: ukf
modes: 1
label: UKF
report: {order: 0, table2: false, figures: 0}
