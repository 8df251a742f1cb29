# The paper's angle matching: modes whose end point is within threshold_deg of the truth's, seen from the actor
_target_: mtp.metrics.distance.AngleDistance
threshold_deg: 5.0
label: angle
