# @package _global_
# The paper's lane-following (LF) model on top of the cpu_small preset: every sample's raster shows
# the lane path its actor followed (light pink, raster.followed_lane), and one trajectory is trained
# per raster (M = 1, where ME and MTP are the same loss). Samples whose actor followed no candidate
# lane are left out (docs/DATA.md). At the paper's size:
#   experiment=lane_following raster=paper raster.followed_lane=overlay backbone=mobilenetv2_100
defaults:
  - cpu_small
  - override /loss: mtp_disp
  - _self_
modes: 1
label: LF
report: {order: 20, table2: true, figures: 0}
raster:
  followed_lane: overlay        # overlay | channel (then raster.channels=4)
data:
  lanes:                        # mtp.data.lanes.LaneConfig
    max_offset_m: 2.5
    max_angle_deg: 35.0
    horizon_s: 6.0
    max_candidates: 6
    min_relative_score: 0.05
    max_follow_offset_m: 1.5
