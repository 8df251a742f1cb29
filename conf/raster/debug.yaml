# The tests' raster (experiment=debug): the paper's 60 m view at 64x64 (0.9375 m/px).
defaults:
  - paper
  - _self_
size: 64
resolution: 0.9375
