# @package _global_
# The paper's model at CPU size on real traffic: MTP-angle, M = 3, raster + state, trained on the train
# recordings of the seven INTERACTION training locations (data=interaction; docs/DATA.md), checkpoint
# chosen by validation (val/ade on a fifth of the val recordings' samples, every epoch), tested on the
# test recordings: python src/train.py experiment=interaction data.root=<dir> test_after_fit=true
# The CPU preset's raster (128x128, the paper's 60 m view) and backbone (MobileNet-v2 width 0.5), one
# sample per vehicle and second (137,743 train samples), 5 epochs of 4,304 steps with the learning rate falling
# to 0 on a cosine (about 50 min on 2 cores; three seeds within 0.03 m of 6 epochs of the paper's step schedule:
# docs/RESULTS.md). As it was until 2026-12-25 (the step schedule, 6 epochs): model/scheduler=step
# model.scheduler.step_size=2000 trainer.max_epochs=6
defaults:
  - override /data: interaction
  - override /raster: cpu
  - override /backbone: mobilenetv2_050
  - override /trainer: cpu
  - override /model/scheduler: cosine   # from 1e-3 to 0 over the run's steps, whatever max_epochs
data:
  samples:
    stride: 10            # one sample per vehicle and second (the windows of the dataset's own count)
  loader:
    batch_size: 32
    num_workers: 0        # the loader in the training process (a worker competed for the 2 cores: docs/BENCHMARKS.md)
model:
  optimizer:
    lr: 1.0e-3
  channels_last: true
trainer:
  precision: auto         # native bf16: the faster of bf16-mixed and 32-true, measured; else 32-true (mtp.hardware)
  max_epochs: 5           # the cosine's 5 epochs end where the step schedule's 6 did (docs/RESULTS.md)
  # validation on a fifth of the val samples, its shards spread over every location (the checkpoint's choice)
  limit_val_batches: 0.2
  log_every_n_steps: 50
