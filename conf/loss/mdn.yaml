# Mixture density network over trajectories, full 2x2 covariance per point
_target_: mtp.models.losses.MDNLoss
label: MDN
