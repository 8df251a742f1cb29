# Not the paper's: a half cosine from model.optimizer.lr down to eta_min over the whole run, stepped every
# optimizer step; T_max left out is filled by the module with the run's length (the trainer's
# estimated_stepping_batches: max_epochs x steps an epoch, or max_steps), so the learning rate reaches
# eta_min on the last step whatever the epochs. Chosen with model/scheduler=cosine.
_target_: torch.optim.lr_scheduler.CosineAnnealingLR
_partial_: true
eta_min: 0.0
