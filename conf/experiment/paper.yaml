# @package _global_
# The paper's setup: 300x300 RGB at 0.2 m/px, MobileNet-v2 from scratch, batch 64 per GPU,
# Adam 1e-4 decayed x0.9 every 20k steps, DDP over all GPUs of the node (trainer.devices=N for N,
# trainer.num_nodes=K under torchrun or SLURM: docs/TRAINING.md, scaling). The paper trained on 16 GPUs
# (effective batch 1024) with this learning rate; on fewer GPUs the configs keep lr and per-GPU batch.
# precision auto: bf16 autocast (the head stays fp32) where the GPU has bf16, else fp32; channels_last.
defaults:
  - override /raster: paper
  - override /backbone: mobilenetv2_100
  - override /trainer: ddp
trainer:
  accelerator: gpu
  devices: -1
  max_epochs: 20
  precision: auto          # bf16-mixed on GPUs with bf16 (Ampere and newer), else 32-true (mtp.hardware)
model:
  channels_last: true
data:
  loader:
    batch_size: 64
    num_workers: 8
    pin_memory: true
