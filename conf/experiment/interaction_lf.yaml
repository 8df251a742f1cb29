# @package _global_
# The paper's lane-following (LF) model on real traffic: experiment=interaction with every sample's raster
# showing the lanelet path its vehicle followed (light pink; the lanelets' centrelines and successors,
# docs/DATA.md), one trajectory per raster (M = 1). Samples whose vehicle followed no candidate lane are
# left out (counted in the manifest).
#   python src/train.py experiment=interaction_lf data.root=<dir> test_after_fit=true
defaults:
  - interaction
  - override /model/scheduler: step   # x0.9 every 2,000 steps: what its results were trained with
  - override /loss: mtp_disp
  - _self_
modes: 1
label: LF
report: {order: 20, table2: true, figures: 0}
raster:
  followed_lane: overlay
data:
  lanes:                        # mtp.data.lanes.LaneConfig, as experiment=lane_following
    max_offset_m: 2.5
    max_angle_deg: 35.0
    horizon_s: 6.0
    max_candidates: 6
    min_relative_score: 0.05
    max_follow_offset_m: 1.5
trainer:
  max_epochs: 2           # its row of the INTERACTION table was trained 2 epochs (experiment=interaction's then)
model:
  scheduler:
    step_size: 2000
