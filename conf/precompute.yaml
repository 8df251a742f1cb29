# python src/precompute.py [data=av2 data.source.root=<dir>] [raster=cpu] [workers=N]
defaults:
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - _self_

horizon: 60     # H: future steps at 10 Hz (the paper: 6 s)
workers: 2      # rendering processes
overwrite: false  # replace a dataset folder made with another config
