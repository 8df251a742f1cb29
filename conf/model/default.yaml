_target_: mtp.models.module.TrajectoryPredictor
backbone: ${backbone.name}
pretrained: ${backbone.pretrained}
in_chans: ${raster.channels}
raster_size: ${raster.size}
modes: ${modes}
horizon: ${horizon}
head_hidden: [512]
dropout: 0.0
state_scale: [10.0, 2.0, 0.5]   # speed m/s, acceleration m/s², heading rate rad/s -> order 1
lr: 1.0e-4                      # the paper: Adam 1e-4, x0.9 every 20k iterations
lr_decay: 0.9
lr_decay_steps: 20000
min_prob: 0.2                   # the paper's mode filter in validation metrics
channels_last: false
fan_deg: 30.0                   # modes start as straight lines spread over +-30 deg ...
fan_speed: 5.0                  # ... at 5 m/s (0, 0: plain init); see docs/TRAINING.md
