# The LightningModule, built by instantiate(cfg.model): backbone and loss come from their groups,
# the head, optimizer and scheduler are partials the module completes.
defaults:
  - _self_
  - scheduler: step             # model.scheduler, stepped every optimizer step: the paper's; model/scheduler=cosine

_target_: mtp.models.module.TrajectoryPredictor
_convert_: all                  # plain lists and dicts (checkpoints stay loadable with weights_only)
backbone: ${backbone}
head:
  _target_: mtp.models.head.MultiModalHead
  _partial_: true               # the module adds in_features (the backbone's pooled width), state_dim, covariance
  modes: ${modes}
  horizon: ${horizon}
  hidden: [512]
  dropout: 0.0
  fan_deg: 30.0                 # modes start as straight lines spread over +-30 deg ...
  fan_speed: 5.0                # ... at 5 m/s (0, 0: plain init); see docs/TRAINING.md
loss: ${loss}
optimizer:                      # the paper: Adam 1e-4, x0.9 every 20k iterations
  _target_: torch.optim.Adam
  _partial_: true
  lr: 1.0e-4
  fused: true                   # one fused kernel for every parameter (the same Adam; the for-loop: false)
metrics: ${metrics}             # validation metrics: the evaluation's own
raster_size: ${raster.size}
state_scale: [1.0, 1.0, 1.0]    # the state enters the head in its own units (m/s, m/s², rad/s), as in the paper;
                                # divided by (10, 2, 0.5) the head hardly used it (docs/RESULTS.md, the 1-s gap)
channels_last: false
inputs: [raster, state]         # what the head sees (ablations: [state] or [raster]); the paper: both;
                                # history adds the past positions' departure from constant velocity
history_steps: ${data.samples.history_steps}   # P, for the history input's width
history_dropout: 0.0            # with history: share of training samples whose history is cut short
mirror: 0.0                     # share of training samples mirrored about the actor's heading (left <-> right,
                                # lane colours and futures with them: mtp.data.augment); not in the paper
actor_column: ${raster.actor_position[0]}   # where the mirror's axis lies (the actor's column, share of the width)
rotate_deg: 0.0                 # every training sample's world rotated about the actor by up to this many degrees
                                # either way (uniform; raster, futures, history with it); real tracks' headings lie
                                # 1.8-10 deg (rms) off their motion: docs/results/heading_offset.md; not the paper's
actor_row: ${raster.actor_position[1]}      # the rotation's centre row (share of the height)
layer_dropout:                  # layer: share of training samples drawn without it (model.layer_dropout.crosswalks=0.5;
                                # from the drawn raster by its colours: mtp.data.augment); 0 everywhere: the paper
  drivable: 0.0
  crosswalks: 0.0
  lanes: 0.0
  lane_direction: 0.0
  actors: 0.0
  history: 0.0
  target: 0.0
mode_temperature: 1.0           # out of training the mode logits are divided by it (calibration; 1: the paper's)
kinematic_prior: none           # cv: modes are offsets from the constant-velocity rollout (not the paper)
compile: false                  # torch.compile the backbone for training (the first steps compile; on 2-core CPUs
                                # measured slower than eager: docs/BENCHMARKS.md, "Training step")
freeze_backbone_steps: 0        # fine-tuning (init_from=<ckpt>): backbone weights and BN statistics fixed for N steps
