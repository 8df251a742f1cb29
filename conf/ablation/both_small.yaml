# @package _global_
# The CPU preset's raster (128 px, 0.47 m/px) on the first 20 scenes: the reference of fine_small.
data:
  max_scenes: 20
label: M=${modes}, 0.47 m/px, 20 scenes
