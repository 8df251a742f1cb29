_target_: lightning.Trainer
accelerator: auto
devices: 1
num_nodes: 1                  # > 1: launched by torchrun or SLURM (docs/TRAINING.md, scaling)
max_epochs: 20
precision: 32-true            # the paper's | auto: bf16-mixed where the device computes bf16 natively, else 32-true
                              # (mtp.hardware; the presets use auto) | any of Lightning's
log_every_n_steps: 50
use_distributed_sampler: false  # MTPDataModule partitions shards by rank itself
deterministic: false
gradient_clip_val: null
max_steps: -1
limit_train_batches: null
limit_val_batches: null
val_check_interval: null
fast_dev_run: false
enable_progress_bar: true
enable_model_summary: true
