# python src/predict.py ckpt_path=<ckpt> [data=av2 data.root=<dir>] [split=test] [out=<dir>] [format=av2]
# Predicts every requested actor at every requested step that has enough history, whether or not a
# future exists; rasters are rendered on the fly (no precompute). Output in the world frame.
defaults:
  - paths: default
  - hydra: default
  - data: null        # null: the data config the checkpoint was trained with
  - evaluation: default   # batch_size, num_workers, accelerator, precision, channels_last, progress, lane_fallback
  - _self_

task_name: predict
ckpt_path: ???
split: test           # train | val | test (official folders, else the scene-id hash, as precompute) | all
threads: null       # CPU threads of this process (torch.set_num_threads; null: torch's default, one a core)
actors: null          # null: data.samples.actors (format=av2: the focal track, any type); focal | scored | all;
                      # or a list of track ids
t: null               # null: the source's "now" (AV2: step 49), else every data.samples.stride steps; or a step
min_history_steps: 1  # valid steps among the data.samples.state_window before t an actor needs
mode_temperature: null   # null: the checkpoint's (model.mode_temperature; 1 before it); T > 0 divides the mode logits
format: parquet       # parquet (predictions.parquet) | av2 (also submission_av2.parquet for the AV2 challenge) |
                      # interpret (also <LOCATION>_sub.csv and submission_interpret.zip for INTERACTION's benchmark:
                      # exactly the cases eval scores, of a checkpoint of experiment=interpret)
out: ${paths.run_dir} # a folder; one that already holds predictions is refused unless overwrite=true
overwrite: false
workers: 2
checkpoint_data_max_scenes: 5000   # without data=: the most scenes the checkpoint's own data config may ask for
# modules besides mtp whose classes a checkpoint may build at its extension points, e.g. [my_pkg.] (docs/RELIABILITY.md)
trusted_targets: []
