# MTP with the displacement distance
_target_: mtp.losses.MTPLoss
alpha: 1.0
distance:
  _target_: mtp.losses.DisplacementDistance
