# Multi-device DDP, one process per device: trainer=ddp trainer.devices=N [trainer.num_nodes=K].
# On one machine Lightning starts ranks 1..N-1 itself, each with this job's own config and run folder
# (mtp.run.distributed.DDPStrategy; works under Hydra multirun); under torchrun or SLURM the launcher
# starts every process. trainer=ddp_spawn is the multiprocessing variant (CPU tests, notebooks).
# Batch size is per device: the effective batch is data.loader.batch_size x devices x num_nodes.
defaults:
  - default
strategy:
  _target_: mtp.run.distributed.DDPStrategy
  find_unused_parameters: false
  process_group_backend: null   # nccl on GPUs, gloo on the CPU
devices: auto                   # every GPU of the node (one process on the CPU); trainer.devices=N for N
num_nodes: 1
sync_batchnorm: false
