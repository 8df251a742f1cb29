"""Experiment trackers beside the CSV log: MLflow (``logger=mlflow``, ``logger=[csv,mlflow]``) and
Weights & Biases (``logger=wandb``, offline by default).

- :func:`prepare_trackers` (before any work): a tracking URI that cannot work is one line (an SQLite
  file's folder is created; a server is asked once, briefly). :func:`resume_kwargs`: a resumed run
  gets its tracker run id back from ``<run>/trackers.json``, so it continues the same tracker run.
- :class:`TrackerRecord` (a callback, rank 0): at fit start the resolved run config as params and the
  tracker run id into ``<run>/trackers.json``.
- :func:`finish_trackers` (after fit and test): the test metrics of ``metrics.json`` as ``test/<key>``
  and the run's files as artifacts (checkpoints, ``metrics.json``, ``tables.md``, ``train_metrics.json``,
  the validation pictures), so the tracker and the run folder agree.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path

import lightning as L
from omegaconf import DictConfig

from mtp.data.store import atomic_write_json, sqlite_problem

log = logging.getLogger(__name__)
MLFLOW = "lightning.pytorch.loggers.MLFlowLogger"
WANDB = "lightning.pytorch.loggers.WandbLogger"
IDS = "trackers.json"


def _mlflow_nodes(cfg: DictConfig) -> list[DictConfig]:
    return [n for n in (cfg.get("logger") or {}).values() if n is not None and n.get("_target_") == MLFLOW]


def _flat(d, prefix="") -> dict[str, str]:
    out = {}
    for k, v in (d or {}).items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flat(v, key + "/"))
        else:
            text = json.dumps(v) if isinstance(v, (list, tuple)) else str(v)
            out[key] = text if len(text) <= 500 else text[:497] + "..."   # MLflow's limit on a param value
    return out


def check_tracking_uri(uri: str, where: str = "logger.mlflow.tracking_uri") -> None:
    """One ``ValueError`` line when ``uri`` cannot work, before any work: no MLflow installed, an
    unknown scheme, an SQLite file whose folder cannot be made, a server that does not answer."""
    try:
        import mlflow  # noqa: F401
    except ImportError:
        raise ValueError(f"{where}: logger=mlflow needs MLflow (pip install -e '.[mlflow]')") from None
    scheme = uri.split(":", 1)[0] if ":" in uri else ""
    if scheme == "sqlite":
        path = Path(uri[len("sqlite:///"):]) if uri.startswith("sqlite:///") else None
        if path is None:
            raise ValueError(f"{where}: '{uri}' is no SQLite URL (sqlite:///<file>)")
        problem = sqlite_problem(path)
        if problem:
            raise ValueError(f"{where}: {problem}; name another file")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ValueError(f"{where}: cannot create {path.parent} for '{uri}' ({e.strerror})") from None
        return
    if scheme in ("http", "https"):
        import urllib.request

        try:
            urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=5).read()
        except Exception as e:  # noqa: BLE001 - any failure to reach the server is the same one line
            raise ValueError(f"{where}: no MLflow server answers at '{uri}' ({type(e).__name__}: {e})") from None
        return
    if scheme == "file" or uri.startswith("/") or scheme == "":
        _check_file_store(uri, where)
        return
    if scheme in ("databricks", "postgresql", "mysql", "mssql"):
        return
    raise ValueError(f"{where}: '{uri}' is no MLflow tracking URI (sqlite:///<file>, http(s)://<server>, "
                     f"databricks, postgresql://..., a folder)")


def _check_file_store(uri: str, where: str) -> None:
    """A folder store (``file:…``, a path): a file in its place is refused, and so is the store where
    the installed MLflow no longer opens folder stores (3.x: "in maintenance mode"), asked of MLflow
    itself before any work (a version that still opens them makes the store's folder, as the run would)."""
    from urllib.parse import unquote, urlparse

    path = Path(unquote(urlparse(uri).path) if uri.startswith("file:") else uri)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{where}: '{uri}' names {path}, a file; MLflow's folder store needs a folder")
    from mlflow.exceptions import MlflowException
    from mlflow.tracking import MlflowClient

    try:
        MlflowClient(tracking_uri=uri).search_experiments(max_results=1)
    except MlflowException as e:
        raise ValueError(f"{where}: MLflow cannot use '{uri}' ({str(e).splitlines()[0][:160]}); use "
                         f"sqlite:///<file> instead") from None


def prepare_trackers(cfg: DictConfig) -> None:
    """Check each tracker's URI before any work (one line when it cannot work)."""
    for node in _mlflow_nodes(cfg):
        check_tracking_uri(str(node.tracking_uri))
    if any(n is not None and n.get("_target_") == WANDB for n in (cfg.get("logger") or {}).values()):
        try:
            import wandb  # noqa: F401
        except ImportError:
            raise ValueError("logger.wandb: logger=wandb needs Weights & Biases (pip install -e '.[wandb]')") from None


def resume_kwargs(node: DictConfig, run_dir: Path) -> dict:
    """For a tracker logger's node: ``run_id`` of the tracker run this run folder already holds
    (``<run>/trackers.json``) when the run resumes (its ``checkpoints/last.ckpt`` exists), else none.
    Given at construction, so the saved run config stays the same on resume."""
    target = node.get("_target_")
    run_dir = Path(run_dir)
    ids = _read_ids(run_dir)
    if not (run_dir / "checkpoints" / "last.ckpt").is_file():
        return {}
    if target == MLFLOW and node.get("run_id") is None and ids.get("mlflow"):
        log.info("MLflow: continuing run %s (%s)", ids["mlflow"], run_dir / IDS)
        return {"run_id": ids["mlflow"]}
    if target == WANDB and node.get("id") is None and ids.get("wandb"):
        log.info("W&B: continuing run %s (%s)", ids["wandb"], run_dir / IDS)
        return {"id": ids["wandb"], "resume": "allow"}
    return {}


def _read_ids(run_dir: Path) -> dict:
    path = Path(run_dir) / IDS
    try:
        return json.loads(path.read_text()) if path.is_file() else {}
    except json.JSONDecodeError:
        return {}


def _mlflow_loggers(trainer: L.Trainer) -> list:
    from lightning.pytorch.loggers import MLFlowLogger

    return [lg for lg in trainer.loggers if isinstance(lg, MLFlowLogger)]


class TrackerRecord(L.Callback):
    """Rank 0 at fit start: the resolved run config as the tracker run's params, and its id into
    ``<run>/trackers.json``."""

    def __init__(self, run_dir: Path, config: dict):
        self.run_dir, self.config = Path(run_dir), config

    def on_fit_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if not trainer.is_global_zero:
            return
        for lg in _mlflow_loggers(trainer):
            params = {f"cfg/{k}": v for k, v in _flat(self.config).items()}
            # MLflow params are immutable: a resumed run logs the new keys, and what changed as tags
            have = lg.experiment.get_run(lg.run_id).data.params
            lg.log_hyperparams({k: v for k, v in params.items() if k not in have})
            for k, v in params.items():
                if k in have and have[k] != v:
                    lg.experiment.set_tag(lg.run_id, f"resumed_with/{k}", v)
            ids = {**_read_ids(self.run_dir), "mlflow": lg.run_id, "mlflow_tracking_uri": lg._tracking_uri,
                   "mlflow_experiment_id": lg.experiment_id}
            atomic_write_json(self.run_dir / IDS, ids)
        for lg in _wandb_loggers(trainer):
            lg.experiment.config.update({f"cfg/{k}": v for k, v in _flat(self.config).items()}, allow_val_change=True)
            atomic_write_json(self.run_dir / IDS, {**_read_ids(self.run_dir), "wandb": lg.version})
            _OPEN_WANDB[str(self.run_dir.resolve())] = lg.experiment   # finished by finish_trackers


def _wandb_loggers(trainer: L.Trainer) -> list:
    from lightning.pytorch.loggers import WandbLogger

    return [lg for lg in trainer.loggers if isinstance(lg, WandbLogger)]


def finish_trackers(cfg: DictConfig, run_dir: Path, result: dict) -> None:
    """After the run: ``test/<key>`` metrics from ``result["test"]`` and the run's files as artifacts,
    into the tracker run of ``<run>/trackers.json``."""
    ids = _read_ids(run_dir)
    _finish_wandb(run_dir, result, ids)
    if not _mlflow_nodes(cfg) or not ids.get("mlflow"):
        return
    from mlflow.tracking import MlflowClient

    client = MlflowClient(ids["mlflow_tracking_uri"])
    run_id, step = ids["mlflow"], int(result.get("global_step") or 0)
    for key, value in (result.get("test") or {}).items():
        client.log_metric(run_id, f"test/{key}", float(value), step=step)
    run_dir = Path(run_dir)
    for name in ("metrics.json", "tables.md", "train_metrics.json", "calibration.png"):
        if (run_dir / name).is_file():
            client.log_artifact(run_id, str(run_dir / name))
    for folder in ("checkpoints", "val_pictures", "sources"):
        if (run_dir / folder).is_dir() and any((run_dir / folder).iterdir()):
            client.log_artifacts(run_id, str(run_dir / folder), artifact_path=folder)
    client.set_terminated(run_id, "FINISHED")
    log.info("MLflow: run %s has the test metrics and the run's files (%s)", run_id, ids["mlflow_tracking_uri"])



_OPEN_WANDB: dict = {}   # run folder -> the W&B run its training opened (this process)
RUN_FILES = ("metrics.json", "tables.md", "train_metrics.json", "calibration.png")
RUN_FOLDERS = ("checkpoints", "val_pictures", "sources")


def _finish_wandb(run_dir: Path, result: dict, ids: dict) -> None:
    """The open W&B run of this process (the logger's): test metrics into its summary, the run's
    files saved with it (offline: queued for ``wandb sync``), then finished."""
    if not ids.get("wandb"):
        return
    run = _OPEN_WANDB.pop(str(Path(run_dir).resolve()), None)
    if run is None or run.id != ids["wandb"]:
        return
    run.summary.update({f"test/{k}": float(v) for k, v in (result.get("test") or {}).items()})
    run_dir = Path(run_dir)
    for name in RUN_FILES:
        if (run_dir / name).is_file():
            run.save(str(run_dir / name), base_path=str(run_dir), policy="now")
    for folder in RUN_FOLDERS:
        for path in sorted((run_dir / folder).rglob("*")) if (run_dir / folder).is_dir() else []:
            if path.is_file():
                run.save(str(path), base_path=str(run_dir), policy="now")
    run.finish()
