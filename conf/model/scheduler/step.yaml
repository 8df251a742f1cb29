# The paper's schedule: x0.9 every 20k optimizer steps (stepped every step). The default.
_target_: torch.optim.lr_scheduler.StepLR
_partial_: true
step_size: 20000
gamma: 0.9
