# CPU preset: same 60 m field of view at 128x128 (0.46875 m/px).
size: 128
resolution: 0.46875
actor_position: [0.5, 0.75]
history_frames: 10
history_stride: 1
lane_thickness: 1
antialias: false
channels: 3
followed_lane: none     # lane-following rasters: none | overlay (light pink over RGB) | channel (4th channel, channels: 4)
followed_lane_width_m: 2.0
