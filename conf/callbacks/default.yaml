checkpoint:
  _target_: mtp.run.callbacks.ModelCheckpoint      # Lightning's, with last.ckpt the latest state (not the best)
  dirpath: ${paths.run_dir}/checkpoints
  filename: "epoch{epoch:03d}-step{step:07d}"   # no metric names: they contain "/"
  auto_insert_metric_name: false
  monitor: val/ade
  mode: min
  save_top_k: 1
  save_last: true
  last_every_minutes: 10   # also mid-epoch, every 10 min of wall time (a killed run resumes from there); null: off
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
val_pictures:         # a grid of validation samples with their predicted modes, every few validation runs
  _target_: mtp.run.callbacks.ValidationPictures
  every_n_val: 5
  num_images: 8
  raster:
    size: ${raster.size}
    resolution: ${raster.resolution}
    actor_position: ${raster.actor_position}
  dirpath: ${paths.run_dir}/val_pictures   # PNG files, for the loggers that take no images (CSV)
