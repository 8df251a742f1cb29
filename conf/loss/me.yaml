# Mixture of experts: sum_m p_m ADE_m
_target_: mtp.losses.MixtureOfExpertsLoss
