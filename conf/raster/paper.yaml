# The paper's input: 300x300 RGB at 0.2 m/px (60 m), actor heading up.
size: 300
resolution: 0.2
actor_position: [0.5, 0.75]   # (column, row) as fractions of size: 45 m ahead, 15 m behind
history_frames: 10            # boxes per actor: now and 9 past steps, fading
history_stride: 1
lane_thickness: 1
antialias: false
channels: 3
# lane-following rasters: none | overlay (light pink over RGB) | channel (4th channel, channels: 4)
followed_lane: none
followed_lane_width_m: 2.0
traffic_lights: false   # lanes in their traffic signal's colour at t (sources with signals: WOMD); not in the paper
drop_layers: []        # layers left out (mtp.data.raster.LAYERS), e.g. [lanes]; eval.py ablate=[…] sets it at test time
