# @package _global_
# experiment=interaction's model and schedule trained on INTERACTION and the built-in world together
# (data=mix_all, trained on the two, the AV2 / WOMD / nuScenes sample sources evaluated each
# validation but never trained on): does mixing the built-in world in help on the real sources?
#   python src/train.py experiment=interaction_mix paths.datasets.interaction=<dir> test_after_fit=true
# Half of each epoch's samples from each (weights 0.5 / 0.5) and as many samples an epoch as
# experiment=interaction's (137,743: the same steps, so the two are compared at the same cost); the
# checkpoint is chosen by val/ade over the two trained sources' val splits.
defaults:
  - override /data: mix_all
  - override /raster: cpu
  - override /backbone: mobilenetv2_050
  - override /trainer: cpu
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
  loader:
    batch_size: 32
    num_workers: 1
model:
  optimizer:
    lr: 1.0e-3
  scheduler:
    step_size: 2000
  channels_last: true
trainer:
  precision: auto
  max_epochs: 2
  limit_val_batches: 0.2
  log_every_n_steps: 50
label: MTP-angle M=3, INTERACTION + built-in world
