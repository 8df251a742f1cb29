# python src/eval.py ckpt_path=<run>/checkpoints/last.ckpt [data=av2 data.root=<dir>] [split=val]
# The model and raster setup come from the checkpoint; only the data may be swapped.
defaults:
  - paths: default
  - hydra: default
  - data: null      # null: the data config the checkpoint was trained with
  - _self_

task_name: eval
ckpt_path: ???
split: test         # train | val | test
shard_dir: null     # evaluate on this precomputed folder (its raster config must match the checkpoint's)
accelerator: auto
batch_size: 256
num_workers: 2
workers: 2          # precompute processes, if the shards are missing
overwrite: false
