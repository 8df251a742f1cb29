# @package _global_
# The paper's setup: 300x300 RGB at 0.2 m/px, MobileNet-v2 from scratch, batch 64 per GPU,
# Adam 1e-4 decayed x0.9 every 20k steps, DDP over all GPUs of the node (trainer.devices=N for N,
# trainer.num_nodes=K under torchrun or SLURM: docs/TRAINING.md, scaling). The paper trained on 16 GPUs
# (effective batch 1024) with this learning rate; on fewer GPUs the configs keep lr and per-GPU batch.
# bf16 autocast (the head stays fp32) and channels_last: the speed of tensor cores, same model.
defaults:
  - override /raster: paper
  - override /backbone: mobilenetv2_100
  - override /trainer: ddp
trainer:
  accelerator: gpu
  devices: -1
  max_epochs: 20
  precision: bf16-mixed
model:
  channels_last: true
data:
  loader:
    batch_size: 64
    num_workers: 8
    pin_memory: true
