"""Multi-process training: Lightning's ``ddp`` under Hydra, launch checks, and who is rank 0.

Three ways a DDP run gets its processes (docs/TRAINING.md, scaling):

- **Lightning launches them** (``trainer=ddp trainer.devices=N``, one machine): the script runs once,
  and at ``fit`` Lightning starts it again for local ranks 1..N-1. Lightning's own re-launch under
  Hydra repeats the whole command line (under ``-m`` every rank 1.. would run the whole sweep) and
  renames the job; :class:`DDPStrategy` starts each rank instead with this job's own config — the
  ``--config-dir/--config-name`` of the command and the job's overrides (``hydra.overrides.task``,
  one job's values in a sweep) — in this job's run folder (``hydra.run.dir``), logging to
  ``<task>_rank<r>.log``. :func:`mtp.cli.entry` records that command in ``$MTP_RANK_ARGV`` for it.
- **torchrun** (``torchrun --nnodes ... src/train.py ... trainer.num_nodes=N``): every process is
  started by torchrun; Lightning's torchelastic environment takes the ranks from it.
- **SLURM** (``hydra/launcher=submitit_slurm`` with ``tasks_per_node`` = GPUs per node, or ``srun``):
  every task runs the job; Lightning's SLURM environment takes the ranks.

In the last two, each process composes its own config, so the run folder must not depend on the
second it started: :func:`mtp.cli.entry` refuses a time-stamped folder there (``hydra.run.dir=``).
:func:`check_trainer` refuses impossible settings before anything heavy starts.
"""
from __future__ import annotations

import json
import logging
import os
import subprocess
import sys

import torch
from lightning.pytorch.strategies import DDPStrategy as _LightningDDP
from lightning.pytorch.strategies.launchers.subprocess_script import _SubprocessScriptLauncher

log = logging.getLogger(__name__)
RANK_ARGV_ENV = "MTP_RANK_ARGV"
MANUAL_VARS = ("MASTER_ADDR", "NODE_RANK", "WORLD_SIZE")   # a launch by hand sets these on every node
RANK_VARS = ("RANK", "LOCAL_RANK", "NODE_RANK", "SLURM_PROCID")


def launcher_environment(env=None) -> str | None:
    """The launcher that started this process with its rank set (``torchrun``, ``slurm`` or
    ``environment variables``: MASTER_ADDR, NODE_RANK and WORLD_SIZE set by hand), or None."""
    env = os.environ if env is None else env
    if env.get("TORCHELASTIC_RUN_ID"):
        return "torchrun"
    if int(env.get("SLURM_NTASKS", "1") or 1) > 1 and env.get("SLURM_JOB_NAME") not in ("bash", "interactive"):
        return "slurm"
    if all(env.get(k) for k in MANUAL_VARS):
        return "environment variables"
    return None


def externally_launched_world(env=None) -> int:
    """How many processes an outside launcher (torchrun, srun) started together, 1 if none did.
    Ranks Lightning starts itself carry ``$MTP_RANK_ARGV``'s run folder and do not count."""
    env = os.environ if env is None else env
    if env.get("TORCHELASTIC_RUN_ID"):
        return int(env.get("WORLD_SIZE", "1") or 1)
    if launcher_environment(env) == "slurm":
        return int(env["SLURM_NTASKS"])
    return 1


def is_launch_leader(env=None) -> bool:
    """Whether this process is (or, before the trainer exists, will be) global rank 0: no rank
    variable of any launcher says otherwise. Only the leader prepares and cleans the run folder."""
    env = os.environ if env is None else env
    return all(int(env.get(k, "0") or 0) == 0 for k in RANK_VARS)


def trainer_devices(trainer) -> int | None:
    """``trainer.devices`` as a number where it is one (None: ``auto`` and device strings Lightning parses)."""
    return _int_devices(trainer.get("devices", 1))


def _int_devices(devices) -> int | None:
    if isinstance(devices, int):
        return devices
    if isinstance(devices, str) and devices.strip().lstrip("-").isdigit():
        return int(devices)
    if isinstance(devices, (list, tuple)):
        return len(devices)
    return None   # "auto", "0,1" strings: Lightning parses them


def check_trainer(trainer, env=None) -> None:
    """One-line errors, before any work starts, for a ``trainer`` config that cannot run here:
    more GPUs than exist, GPUs on a machine without CUDA, DDP on the CPU without gloo,
    ``num_nodes > 1`` without a launcher that starts a process per device on every node."""
    env = os.environ if env is None else env
    strategy = trainer.get("strategy", "auto")
    name = strategy if isinstance(strategy, str) else str(strategy.get("_target_", ""))
    accelerator = str(trainer.get("accelerator", "auto"))
    devices = _int_devices(trainer.get("devices", 1))
    num_nodes = int(trainer.get("num_nodes", 1) or 1)
    if num_nodes < 1:
        raise ValueError(f"trainer.num_nodes must be >= 1, got {num_nodes}")
    if devices is not None and (devices == 0 or devices < -1):
        raise ValueError(f"trainer.devices must be >= 1 or -1 (all), got {trainer.get('devices')}")
    if accelerator in ("gpu", "cuda"):
        have = torch.cuda.device_count()
        if have == 0:
            raise ValueError(f"trainer.accelerator={accelerator} but this machine has no CUDA GPU (torch "
                             f"{torch.__version__}, CUDA {'built' if torch.version.cuda else 'not built'}); use "
                             f"trainer.accelerator=cpu, or install the torch build that matches your CUDA")
        if devices is not None and devices > have:
            raise ValueError(f"trainer.devices={devices} but this machine has {have} CUDA GPU"
                             f"{'s' if have != 1 else ''}; set trainer.devices={have} (or -1 for all)")
    distributed = "ddp" in name.lower() or (devices or 1) > 1 or num_nodes > 1
    on_cpu = accelerator == "cpu" or (accelerator == "auto" and not torch.cuda.is_available())
    if distributed and on_cpu and not (torch.distributed.is_available() and torch.distributed.is_gloo_available()):
        raise ValueError(f"trainer.strategy={name or strategy} on the CPU needs torch.distributed with the gloo "
                         f"backend, which this torch build ({torch.__version__}) lacks; train with trainer.devices=1")
    if num_nodes > 1 and launcher_environment(env) is None:
        raise ValueError(f"trainer.num_nodes={num_nodes} needs a launcher that starts the processes of every node: "
                         f"torchrun --nnodes {num_nodes} --nproc-per-node <GPUs> ... src/train.py ..., SLURM "
                         f"(hydra/launcher=submitit_slurm, or srun), or MASTER_ADDR, MASTER_PORT, NODE_RANK and "
                         f"WORLD_SIZE set on each node (docs/TRAINING.md, scaling)")


def rank_command(local_rank: int) -> list[str]:
    """The command that starts local rank ``local_rank`` of this job: ``$MTP_RANK_ARGV`` (set by
    :func:`mtp.cli.entry`) with the rank's log name, else the script's own command line."""
    recorded = os.environ.get(RANK_ARGV_ENV)
    if not recorded:
        return [sys.executable, os.path.abspath(sys.argv[0]), *sys.argv[1:]]
    spec = json.loads(recorded)
    return [sys.executable, *spec["argv"], f"hydra.job.name={spec['job_name']}_rank{local_rank}"]


class _RankLauncher(_SubprocessScriptLauncher):
    """Lightning's subprocess launcher, starting ranks with :func:`rank_command`."""

    def _call_children_scripts(self) -> None:
        self._check_can_spawn_children()
        env = self.cluster_environment
        os.environ.update(MASTER_ADDR=env.main_address, MASTER_PORT=str(env.main_port), NODE_RANK=str(env.node_rank()),
                          LOCAL_RANK=str(env.local_rank()), WORLD_SIZE=str(self.num_processes * self.num_nodes))
        self.procs = []
        for local_rank in range(1, self.num_processes):
            child = dict(os.environ, LOCAL_RANK=str(local_rank))
            if os.environ.get("PL_GLOBAL_SEED") is None:
                child.pop("PL_GLOBAL_SEED", None)
            command = rank_command(local_rank)
            log.info("starting local rank %d: %s", local_rank, " ".join(command))
            self.procs.append(subprocess.Popen(command, env=child))


class DDPStrategy(_LightningDDP):
    """Lightning's ``ddp`` (one process per device) whose re-launched ranks run this Hydra job's
    own config in its run folder (see the module docstring)."""

    def _configure_launcher(self) -> None:
        if self._start_method == "popen":
            self._launcher = _RankLauncher(self.cluster_environment, self.num_processes, self.num_nodes)
        else:
            super()._configure_launcher()


DISTRIBUTED_ENV = ("MASTER_ADDR", "MASTER_PORT", "NODE_RANK", "LOCAL_RANK", "WORLD_SIZE")


class ProcessGroupScope:
    """Around one ``fit`` in a process that may run several (a Hydra multirun): afterwards the
    process group is destroyed and the rendezvous variables the launcher set are removed, so the
    next job's ranks meet afresh."""

    def __enter__(self):
        self.before = {k: os.environ.get(k) for k in DISTRIBUTED_ENV}
        return self

    def __exit__(self, *exc):
        if torch.distributed.is_available() and torch.distributed.is_initialized():
            torch.distributed.destroy_process_group()
        for k, v in self.before.items():
            if v is None:
                os.environ.pop(k, None)
        return False
