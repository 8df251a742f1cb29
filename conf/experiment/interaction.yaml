# @package _global_
# The paper's model at CPU size on real traffic: MTP-angle, M = 3, raster + state, trained on the train
# recordings of the seven INTERACTION training locations (data=interaction; docs/DATA.md), checkpoint
# chosen by validation (val/ade on a fifth of the val recordings' samples, every epoch), tested on the
# test recordings: python src/train.py experiment=interaction data.root=<dir> test_after_fit=true
# The CPU preset's raster (128x128, the paper's 60 m view) and backbone (MobileNet-v2 width 0.5), one
# sample per vehicle and second (137,743 train samples), 6 epochs of 4,304 steps (about an hour on 2 cores; its
# validation curve still falls: docs/RESULTS.md); trainer.max_epochs=N trains on (the same command resumes).
defaults:
  - override /data: interaction
  - override /raster: cpu
  - override /backbone: mobilenetv2_050
  - override /trainer: cpu
data:
  samples:
    stride: 10            # one sample per vehicle and second (the windows of the dataset's own count)
  loader:
    batch_size: 32
    num_workers: 0        # the loader in the training process (a worker competed for the 2 cores: docs/BENCHMARKS.md)
model:
  optimizer:
    lr: 1.0e-3
  scheduler:
    step_size: 2000       # x0.9 every 2,000 steps (4,300 steps an epoch)
  channels_last: true
trainer:
  precision: auto         # native bf16: the faster of bf16-mixed and 32-true, measured; else 32-true (mtp.hardware)
  max_epochs: 6           # the 6th epoch still took -0.18 m off val @6s (mean of three seeds: docs/RESULTS.md)
  # validation on a fifth of the val samples, its shards spread over every location (the checkpoint's choice)
  limit_val_batches: 0.2
  log_every_n_steps: 50
