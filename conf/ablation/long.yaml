# @package _global_
# Three times the CPU sweep's training (6 epochs instead of 2, the same learning-rate schedule per
# step): the effect of training length.
trainer:
  max_epochs: 6
label: M=${modes}, 6 epochs
