# @package _global_
# The paper's raster (300 px at 0.2 m/px, the same 60 m view) with the CPU preset's backbone, on the
# first 20 scenes (a small run: 300 px costs ~5x the compute of 128 px): the effect of resolution,
# against both_small.
defaults:
  - override /raster: paper
data:
  max_scenes: 20
label: M=${modes}, 0.2 m/px, 20 scenes
