# DDP with processes started by multiprocessing (Lightning's ddp_spawn) instead of re-launching the
# script: for CPU tests and notebooks. Slower to start, pickles the module and loaders, one node only
# (Lightning's docs); on GPUs use trainer=ddp.
defaults:
  - default
strategy: ddp_spawn
devices: 2
sync_batchnorm: false
