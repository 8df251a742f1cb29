# python src/eval.py ckpt_path=<run>/checkpoints/last.ckpt [data=av2 data.root=<dir>] [split=val]
# python src/eval.py model=ukf | model=cv [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
# A checkpoint brings its model and raster setup; only the data may be swapped. A baseline
# (model=ukf, model=cv) takes data=synthetic raster=paper unless told otherwise.
defaults:
  - paths: default
  - hydra: default
  - data: null      # null: the data config the checkpoint was trained with
  - raster: null    # baselines only (a checkpoint keeps its own)
  - model: null     # ukf | cv: a baseline instead of a checkpoint
  - _self_

task_name: eval
ckpt_path: null
split: test         # train | val | test
shard_dir: null     # evaluate on this precomputed folder (its raster config must match the checkpoint's)
horizon: 60         # baselines (a checkpoint keeps its own)
seed: 0
min_prob: 0.2       # the paper's mode filter: modes below it are not scored
ks: [1, 6]          # minADE_k / minFDE_k / miss rate / brier-minFDE_k, k capped at M
calibration_bins: 10
accelerator: auto   # auto | cpu | cuda
precision: "32"     # 32 | bf16 (autocast)
batch_size: 256
num_workers: 2
workers: 2          # precompute processes, if the shards are missing
overwrite: false
progress: true
