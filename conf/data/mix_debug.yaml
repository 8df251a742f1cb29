# The tests' mix (debug=tiny data=mix_debug): two tiny worlds of different seeds, 3:1 in the
# training samples, one loader process.
defaults:
  - _base
  - debug@sources.town_a
  - debug@sources.town_b
  - _self_
name: mix_debug
sources:
  town_a:
    weight: 0.75
  town_b:
    weight: 0.25
    source:
      seed: 5
train_on: null
epoch_samples: null
strict: true
loader:
  batch_size: 8
  num_workers: 0
