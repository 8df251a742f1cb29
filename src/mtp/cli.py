"""Entry-point helpers: Hydra wiring, and bad input ending in one clear line, not a traceback.

The only module that reads Hydra's global state: :func:`entry` copies the run directory Hydra
chose into ``cfg.paths.run_dir``, and everything below reads it from there."""
from __future__ import annotations

import functools
import hashlib
import os
import sys
from pathlib import Path

from hydra.errors import InstantiationException
from omegaconf import OmegaConf
from omegaconf.errors import MissingMandatoryValue

from mtp.data.store import ShardError, sqlite_problem

REPO_ROOT = Path(__file__).resolve().parents[2]  # src/mtp/cli.py -> repository root


def _short_hash(text) -> str:
    """``${mtp_hash:…}``: 10 hex digits of sha256 of the text (a search trial's folder name, from its
    overrides: unique per parameter set, short enough for any file system)."""
    return hashlib.sha256(str(text).encode()).hexdigest()[:10]


def _resolver_error(message: str):
    """A resolver's user error: Hydra's sweeper resolves before any entry point runs (so no
    :func:`clear_errors`), and would print three tracebacks; this is the same one line and status 2."""
    print(f"error: {message}", file=sys.stderr)
    sys.exit(2)


def _check_storage(path: Path) -> None:
    problem = sqlite_problem(path)
    if problem:
        _resolver_error(f"hydra.sweeper.storage: {problem}; name another file (hydra.sweeper.storage=sqlite:///...)")


def _sqlite_url(path) -> str:
    """``${mtp_sqlite:<file>}``: the SQLAlchemy URL of an SQLite file, its folder created (an Optuna
    study in a sweep folder that does not exist yet: the sweeper opens it before any job runs). A
    file there that is no SQLite database is refused, never overwritten."""
    path = Path(str(path)).expanduser().resolve()
    _check_storage(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return f"sqlite:///{path}"


def _study_seed(storage, study_name, seed) -> int:
    """``${mtp_study_seed:<storage>,<study>,<seed>}``: ``seed`` plus the trials the Optuna study
    already holds (0 for a new one), so a relaunched search draws new points instead of repeating
    the first launch's, and the same sequence of launches draws the same points."""
    import optuna

    if str(storage).startswith("sqlite:///"):
        _check_storage(Path(str(storage)[len("sqlite:///"):]))
    try:
        n = len(optuna.load_study(study_name=str(study_name), storage=str(storage)).trials)
    except KeyError:          # no such study yet
        n = 0
    except Exception as e:    # noqa: BLE001 - a storage that cannot be opened: one line, whatever the driver raised
        _resolver_error(f"hydra.sweeper.storage: cannot open the Optuna study '{study_name}' in {storage} "
                        f"({type(e).__name__}: {str(e).splitlines()[0][:160]})")
    return int(seed) + n


OmegaConf.register_new_resolver("mtp_hash", _short_hash, replace=True)
OmegaConf.register_new_resolver("mtp_study_seed", _study_seed, replace=True)
OmegaConf.register_new_resolver("mtp_sqlite", _sqlite_url, replace=True)
# ``${mtp_pid:}``: this process's id (train's staging folder for the run record: mtp.run.record)
OmegaConf.register_new_resolver("mtp_pid", lambda: os.getpid(), replace=True)
# ``${mtp_or:${hydra:runtime.choices.baseline},mtp}``: a config group's choice, or the fallback where it has none
OmegaConf.register_new_resolver("mtp_or", lambda value, fallback: fallback if value in (None, "None", "null")
                                else value, replace=True)
SAMPLE_DATA_ENV = "MTP_SAMPLE_DATA"


def sample_data_dir() -> Path:
    """The folder of the real sample data (``av2-forecasting/``, ``womd/``, …): ``$MTP_SAMPLE_DATA``,
    else ``../shared/data`` beside the repository (the configs' ``paths.sample_data``)."""
    return Path(os.environ.get(SAMPLE_DATA_ENV) or REPO_ROOT.parent / "shared" / "data")
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, ShardError, MissingMandatoryValue,
               InstantiationException)


def _message(e: BaseException) -> str:
    """The one line of a user error. An error raised in a DataLoader worker arrives with the
    worker's traceback in its message ("Caught ValueError in DataLoader worker process 0. Original
    Traceback …"): its last line is the error itself."""
    text = str(e).strip()
    if "Original Traceback" in text:
        last = text.splitlines()[-1].strip()
        text = last.split(": ", 1)[1] if ": " in last and last.split(": ", 1)[0].isidentifier() else last
    return text or type(e).__name__


def clear_errors(fn):
    """Run ``fn``; a user error is printed as ``error: <message>`` and exits with status 2."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except USER_ERRORS as e:
            while isinstance(e, InstantiationException) and e.__cause__ is not None:
                e = e.__cause__  # Hydra wraps errors raised in constructors
            print(f"error: {_message(e)}", file=sys.stderr)
            sys.exit(2)

    return wrapper


HELP_FLAGS = ("--help", "-h")


def config_groups(conf: Path = REPO_ROOT / "conf") -> dict[str, list[str]]:
    """{group: its options} of the config folder (``loss/distance`` for nested groups), read from the
    folder alone (Hydra's own ``--help`` composes every option to list them; docs/BENCHMARKS.md times both)."""
    out = {}
    for folder in sorted(p for p in conf.rglob("*") if p.is_dir() and p.name != "__pycache__"):
        options = sorted(f.stem for f in folder.glob("*.yaml") if not f.stem.startswith("_"))
        if options:
            out[folder.relative_to(conf).as_posix()] = options
    return out


def help_text(script: str) -> str:
    """``--help``: what to type, the config groups and their options, where to read more."""
    groups = "\n".join(f"  {g}: {', '.join(opts)}" for g, opts in config_groups().items())
    return (f"mtp {script}: multimodal trajectory prediction (Cui et al., ICRA 2019)\n\n"
            f"Usage: python src/{script}.py [group=option ...] [key.path=value ...]\n"
            f"       (installed: mtp-{script.replace('_', '-')} [group=option ...] [key.path=value ...])\n"
            f"e.g.   python src/train.py experiment=cpu_small loss=mtp_angle modes=3 test_after_fit=true\n\n"
            f"Config groups (group=option):\n{groups}\n\n"
            f"The whole composed config: python src/{script}.py [overrides] --cfg job (--package <key> for one part);\n"
            f"Hydra's own flags: --hydra-help. Docs: README.md and docs/ (DATA, TRAINING, EVALUATION, PREDICTION,\n"
            f"RELIABILITY, RESULTS).")


def entry(config_name: str):
    """``@entry("train")`` makes a Hydra main from ``conf/<config_name>.yaml`` with clear errors;
    the decorated function gets the composed config with ``paths.run_dir`` set to Hydra's run
    (or multirun job) directory.

    ``MTP_ROOT`` (default: this repository) anchors ``paths`` in the configs, so runs land in
    the repository's ``data/`` and ``outputs/`` whatever the working directory.
    """
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import open_dict

    os.environ.setdefault("MTP_ROOT", str(REPO_ROOT))
    if any(a in HELP_FLAGS for a in sys.argv[1:]):
        print(help_text(Path(sys.argv[0]).stem if sys.argv[0].endswith(".py") else config_name))
        sys.exit(0)

    def decorate(fn):
        @functools.wraps(fn)
        def main(cfg):
            from mtp.run import record
            from mtp.run.precheck import precheck

            hydra_cfg = HydraConfig.get()
            record.stage(hydra_cfg.runtime.output_dir, hydra_cfg.output_subdir)
            try:
                precheck(cfg)                 # a bad value: one line before torch and Lightning are imported
                if cfg.get("threads") is not None:    # this process's CPU threads (train, eval, predict: threads=N)
                    import torch

                    torch.set_num_threads(int(cfg.threads))
                with open_dict(cfg):
                    cfg.paths.run_dir = hydra_cfg.runtime.output_dir
                _record_rank_command(hydra_cfg)
                return fn(cfg)
            finally:
                record.discard()              # a record not committed (refused, skipped) leaves .hydra/ as it was

        return hydra.main(version_base="1.3", config_path=str(REPO_ROOT / "conf"), config_name=config_name)(
            clear_errors(main))

    return decorate


CONFIG_FLAGS = ("-cd", "--config-dir", "-cn", "--config-name", "-cp", "--config-path")


def rank_argv(argv: list[str], task_overrides: list[str], run_dir: str) -> list[str]:
    """The command line (without the interpreter) that runs one job of ``argv`` alone in
    ``run_dir``: the script, its config flags, the job's own overrides (one job's values in a
    sweep), a single run (``hydra.mode=RUN``) and no second ``.hydra/`` folder."""
    keep, i = [os.path.abspath(argv[0])], 1
    while i < len(argv):
        arg = argv[i]
        if arg in CONFIG_FLAGS and i + 1 < len(argv):
            keep += [arg, argv[i + 1]]
            i += 1
        elif arg.split("=", 1)[0] in CONFIG_FLAGS:
            keep.append(arg)
        i += 1
    return keep + list(task_overrides) + [f'hydra.run.dir="{run_dir}"', "hydra.output_subdir=null", "hydra.mode=RUN"]


def _record_rank_command(hydra_cfg) -> None:
    """For Lightning-launched DDP ranks (:class:`mtp.run.distributed.DDPStrategy`): this job's
    command in ``$MTP_RANK_ARGV``. Under torchrun or srun every process composes its own config,
    so a run folder named by the second it started would differ between ranks: refused."""
    import json

    from hydra.types import RunMode

    from mtp.run.distributed import RANK_ARGV_ENV, externally_launched_world

    overrides = list(hydra_cfg.overrides.task)
    world = externally_launched_world()
    explicit = any(o.split("=", 1)[0].lstrip("+~") == "hydra.run.dir" for o in hydra_cfg.overrides.hydra)
    if world > 1 and hydra_cfg.mode == RunMode.RUN and not explicit:
        raise ValueError(f"{world} processes were launched together (torchrun / srun); give them one run "
                         f"folder: hydra.run.dir=outputs/train/<name> (a time-stamped folder differs between ranks)")
    os.environ[RANK_ARGV_ENV] = json.dumps({"argv": rank_argv(sys.argv, overrides, hydra_cfg.runtime.output_dir),
                                           "job_name": hydra_cfg.job.name})
