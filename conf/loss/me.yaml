# Mixture of experts: sum_m p_m ADE_m
_target_: mtp.models.losses.MixtureOfExpertsLoss
label: ME                       # table rows: "ME M=<modes>"
