# MTP with the angle distance (the paper's choice for intersections)
_target_: mtp.losses.MTPLoss
alpha: 1.0
distance:
  _target_: mtp.losses.AngleDistance
  threshold_deg: 5.0
