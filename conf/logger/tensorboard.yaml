# needs the tensorboard extra: pip install -e ".[tensorboard]" (the [test] extra has it); view with
# `tensorboard --logdir outputs/train/<run>/tensorboard` (scalars and the val/predictions pictures)
tensorboard:
  _target_: lightning.pytorch.loggers.TensorBoardLogger
  save_dir: ${paths.run_dir}
  name: tensorboard
  version: ""
