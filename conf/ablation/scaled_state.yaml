# @package _global_
# The state divided by (10, 2, 0.5) before the head, the model default until 2026-12-15 (the head then
# hardly used it next to the raster features: docs/RESULTS.md, the 1-s gap).
model:
  state_scale: [10.0, 2.0, 0.5]
label: M=${modes}, state / (10, 2, 0.5)
