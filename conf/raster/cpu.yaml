# CPU preset: the paper's raster (raster/paper) with the same 60 m field of view at 128x128 (0.46875 m/px).
defaults:
  - paper
  - _self_
size: 128
resolution: 0.46875
