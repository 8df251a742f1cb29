# MTP: CE(m*) + alpha ADE(m*), the winning mode m* chosen by a distance function (loss/distance=angle|displacement)
defaults:
  - distance: angle
  - _self_
_target_: mtp.models.losses.MTPLoss
alpha: 1.0
label: MTP-${.distance.label}   # MTP-angle, MTP-disp
