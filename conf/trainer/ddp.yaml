# Multi-device DDP: trainer=ddp trainer.devices=N. ddp_spawn starts the workers with
# multiprocessing instead of re-launching the script, so it works under Hydra multirun.
defaults:
  - default
strategy: ddp_spawn
devices: 2
sync_batchnorm: false
