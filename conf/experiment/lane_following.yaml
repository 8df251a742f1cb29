# @package _global_
# The paper's lane-following (LF) model, sized like cpu_small for a 2-core CPU: every sample's
# raster shows the lane path its actor followed (light pink, raster.followed_lane), and one
# trajectory is trained per raster (M = 1, where ME and MTP are the same loss). Samples whose actor
# followed no candidate lane are left out (docs/DATA.md). At the paper's size:
#   experiment=lane_following raster=paper raster.followed_lane=overlay backbone=mobilenetv2_100
defaults:
  - override /raster: cpu
  - override /backbone: mobilenetv2_050
  - override /trainer: cpu
  - override /loss: mtp_disp
modes: 1
raster:
  followed_lane: overlay        # overlay | channel (then raster.channels=4)
data:
  lanes:                        # mtp.lanes.LaneConfig
    max_offset_m: 2.5
    max_angle_deg: 35.0
    horizon_s: 6.0
    max_candidates: 6
    min_relative_score: 0.05
    max_follow_offset_m: 1.5
  source:
    num_scenes: 60
  loader:
    batch_size: 32
    num_workers: 2
model:
  lr: 1.0e-3
  lr_decay_steps: 500
  channels_last: true
trainer:
  precision: bf16-mixed
  max_epochs: 3
  log_every_n_steps: 20
