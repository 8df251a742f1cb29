# python src/eval.py ckpt_path=<run>/checkpoints/last.ckpt [data=av2 data.root=<dir>] [split=val]
# python src/eval.py baseline=ukf | baseline=cv [data=av2 data.root=<dir>] [raster=cpu] [shard_dir=<dir>]
# A checkpoint brings its model and raster setup; only the data may be swapped. A baseline
# (baseline=ukf, baseline=cv) takes data=synthetic raster=paper unless told otherwise.
defaults:
  - paths: default
  - hydra: default
  - data: null        # null: the data config the checkpoint was trained with
  - raster: null      # baselines only (a checkpoint keeps its own)
  - metrics: default
  - evaluation: default
  - baseline: null    # ukf | cv: a baseline instead of a checkpoint
  - _self_

task_name: eval
ckpt_path: null
checkpoint_data_max_scenes: 5000   # without data=: the most scenes the checkpoint's own data config may ask for
# modules besides mtp whose classes a checkpoint may build at its extension points, e.g. [my_pkg.] (docs/RELIABILITY.md)
trusted_targets: []
split: test         # train | val | test | all (every split: e.g. a handful of real scenes of another source)
threads: null       # CPU threads of this process (torch.set_num_threads; null: torch's default, one a core)
mode_temperature: null   # null: the checkpoint's (model.mode_temperature; 1 before it); T > 0 divides the mode logits
ablate: []          # raster layers the test rasters leave out (mtp.data.raster.LAYERS), e.g. [lanes], and state
                    # fields set to 0 (state.acceleration, state.heading_rate: mtp.evaluation.ablation)
shard_dir: null     # evaluate on this precomputed folder (its raster config must match the checkpoint's)
horizon: 60         # baselines (a checkpoint keeps its own)
seed: 0
workers: 2          # precompute processes, if the shards are missing
overwrite: false
