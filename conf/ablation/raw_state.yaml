# @package _global_
# The state enters the head in its own units (m/s, m/s², rad/s) instead of divided by (10, 2, 0.5):
# the effect of the state normalisation (sweeps/gap_1s.yaml). The model default since 2026-12-15.
model:
  state_scale: [1.0, 1.0, 1.0]
label: M=${modes}, state unscaled
