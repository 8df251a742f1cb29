# The mode with the smallest average displacement
_target_: mtp.metrics.distance.DisplacementDistance
label: disp
