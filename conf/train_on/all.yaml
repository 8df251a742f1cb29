# @package _global_
# A row of the cross-dataset matrix: trained on every source of the mix (its weights; null: by size).
data:
  train_on: null
label: trained on all
report: {order: 200}
