# Weights & Biases (pip install -e '.[wandb]'): logger=wandb, or 'logger=[csv,wandb]'. Offline by
# default (no network needed: the run is written under <run>/wandb/offline-run-*; upload it later with
# `wandb sync <run>/wandb/offline-run-*`); logger.wandb.offline=false after `wandb login` logs live.
# The same content as logger=mlflow: the resolved config, every metric and test/<key> after test, the
# checkpoints, metrics.json and the validation pictures; a resumed run continues the same W&B run.
wandb:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: mtp
  name: ${label}
  save_dir: ${paths.run_dir}
  offline: true
  log_model: false        # the run's files are saved by mtp at the end of the run
