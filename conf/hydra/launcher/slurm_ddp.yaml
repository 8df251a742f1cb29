# @package hydra.launcher
# One SLURM job per run (per row of a sweep) that trains with DDP over trainer.num_nodes nodes of
# trainer.devices GPUs each: SLURM starts one task per GPU and Lightning's SLURM environment gives
# each its rank (no re-launch). Needs the [sweeps] extra (hydra-submitit-launcher).
#   python src/train.py -m hydra/launcher=slurm_ddp experiment=paper trainer.devices=8 trainer.num_nodes=2 \
#     hydra.launcher.partition=<partition> [hydra.launcher.timeout_min=2880]
defaults:
  - submitit_slurm
nodes: ${trainer.num_nodes}
tasks_per_node: ${trainer.devices}   # one process per GPU (trainer.devices must be a number here)
gpus_per_node: ${trainer.devices}
cpus_per_task: ${data.loader.num_workers}   # the loader workers of each rank
mem_gb: null
timeout_min: 1440
setup:                                # run in the job script before the tasks start
  - export OMP_NUM_THREADS=1
