# @package _global_
# experiment=interaction's model and schedule trained on INTERACTION and the built-in world together
# (data=mix_all, trained on the two, the AV2 / WOMD / nuScenes sample sources evaluated each
# validation but never trained on): does mixing the built-in world in help on the real sources?
#   python src/train.py experiment=interaction_mix paths.datasets.interaction=<dir> test_after_fit=true
# Half of each epoch's samples from each (weights 0.5 / 0.5) and as many samples an epoch as
# experiment=interaction's (137,743: the same steps, so the two are compared at the same cost); the
# checkpoint is chosen by val/ade over the two trained sources' val splits.
defaults:
  - interaction
  - override /model/scheduler: step   # x0.9 every 2,000 steps: what its results were trained with
  - override /data: mix_all
  - _self_
data:
  train_on: [synthetic, interaction]
  epoch_samples: 137743
  sources:
    synthetic:
      weight: 0.5
    interaction:
      weight: 0.5
      samples:
        stride: 10        # as experiment=interaction: one sample per vehicle and second
label: MTP-angle M=3, INTERACTION + built-in world
trainer:
  max_epochs: 2           # compared with experiment=interaction at 2 epochs each (the same steps)
model:
  scheduler:
    step_size: 2000
