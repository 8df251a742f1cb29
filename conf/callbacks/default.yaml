checkpoint:
  _target_: lightning.pytorch.callbacks.ModelCheckpoint
  dirpath: ${paths.run_dir}/checkpoints
  filename: "epoch{epoch:03d}-step{step:07d}"   # no metric names: they contain "/"
  auto_insert_metric_name: false
  monitor: val/ade
  mode: min
  save_top_k: 1
  save_last: true
lr_monitor:
  _target_: lightning.pytorch.callbacks.LearningRateMonitor
  logging_interval: step
progress:
  _target_: lightning.pytorch.callbacks.TQDMProgressBar
  refresh_rate: 10
