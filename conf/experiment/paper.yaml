# @package _global_
# The paper's setup: 300x300 RGB at 0.2 m/px, MobileNet-v2 from scratch, batch 64 per GPU,
# Adam 1e-4 decayed x0.9 every 20k steps, DDP over all GPUs of the node.
defaults:
  - override /raster: paper
  - override /backbone: mobilenetv2_100
  - override /trainer: ddp
trainer:
  accelerator: gpu
  devices: -1
  max_epochs: 20
data:
  loader:
    batch_size: 64
    num_workers: 8
    pin_memory: true
