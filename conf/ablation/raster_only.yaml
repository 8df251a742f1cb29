# @package _global_
# The head sees the raster features alone (the actor's state only as drawn in the raster).
model:
  inputs: [raster]
label: M=${modes}, raster only
