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
lane_fallback: cv   # lane-following checkpoints: who predicts actors without a candidate lane,
                    # cv | ukf | <MTP checkpoint trained on the LF raster setup without the lane layer>
horizon: 60         # baselines (a checkpoint keeps its own)
seed: 0
min_prob: 0.2       # the paper's mode filter: modes below it are not scored
ks: [1, 6]          # minADE_k / minFDE_k / miss rate / brier-minFDE_k, k capped at M
calibration_bins: 10
accelerator: auto   # auto | cpu | cuda
precision: auto     # auto (bf16 on CPU, 32 on CUDA) | 32 | bf16: backbone under bf16 autocast, head in fp32;
                    # on CPU 1.8x faster than 32 with the same ADE/FDE to 4 decimals (docs/BENCHMARKS.md)
channels_last: true # memory layout for the backbone at inference (the same model; faster on CPU)
batch_size: 256
num_workers: 2
workers: 2          # precompute processes, if the shards are missing
overwrite: false
progress: true
