# python src/train.py loss=mtp_angle modes=3 [experiment=cpu_small] [trainer=ddp trainer.devices=N]
defaults:
  - _self_             # first, so that method= and experiment= can set modes and the rest
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - backbone: mobilenetv2_100
  - model: default
  - loss: mtp_angle
  - trainer: default
  - logger: csv
  - callbacks: default
  - method: null       # a row of the paper's Table I (loss + modes, or ukf); see sweeps/
  - experiment: null

task_name: train
modes: 3        # M; modes=1 is the single-trajectory predictor (STP)
horizon: 60     # H: future steps at 10 Hz (6 s)
seed: 0         # model init, shuffling, dropout; recorded in the run config and checkpoint
workers: 2      # precompute processes, if the shards are missing
overwrite: false
ckpt_path: null # resume: path to a last.ckpt
test_after_fit: false
