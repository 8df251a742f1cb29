"""From a composed Hydra config to the objects the entry points run."""
from __future__ import annotations

import fcntl
import logging
from pathlib import Path

from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf

from mtp.precompute import DatasetSpec, precompute
from mtp.raster import RasterConfig
from mtp.samples import SampleConfig
from mtp.store import read_manifest

log = logging.getLogger(__name__)


def _plain(node) -> dict:
    return OmegaConf.to_container(node, resolve=True)


def dataset_spec(cfg: DictConfig) -> DatasetSpec:
    """The content-defining part of ``cfg.data`` and ``cfg.raster``."""
    samples = _plain(cfg.data.samples)
    samples["actor_types"] = tuple(samples["actor_types"])
    raster = _plain(cfg.raster)
    raster["actor_position"] = tuple(raster["actor_position"])
    return DatasetSpec(name=cfg.data.name, source=_plain(cfg.data.source), samples=SampleConfig(**samples),
                       raster=RasterConfig(**raster), split=_plain(cfg.data.split),
                       codec=cfg.data.store.codec, scenes_per_shard=int(cfg.data.store.scenes_per_shard),
                       lanes=_plain(cfg.data.lanes) if cfg.data.get("lanes") is not None else None)


def shard_dir(cfg: DictConfig) -> Path:
    """``data.store.dir`` if set, else ``<paths.data_dir>/shards/<data.name>-<config hash>``."""
    if cfg.data.store.get("dir"):
        return Path(cfg.data.store.dir)
    return dataset_spec(cfg).default_dir(Path(cfg.paths.data_dir) / "shards")


def ensure_dataset(cfg: DictConfig, progress: bool = True) -> Path:
    """Precompute the shards for ``cfg`` unless a complete set is already on disk. Runs of a
    parallel sweep that need the same shards wait on a file lock, so the shards are made once."""
    out = shard_dir(cfg)
    spec = dataset_spec(cfg)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.parent / f".{out.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        manifest = read_manifest(out)
        if manifest is None or not manifest.get("complete") or manifest.get("config_hash") != spec.hash():
            log.info("precomputing %s into %s", spec.name, out)
            source = instantiate(cfg.data.source)
            precompute(source, spec, out, workers=int(cfg.get("workers", 2)),
                       overwrite=bool(cfg.get("overwrite", False)), progress=progress)
    return out


def build_datamodule(cfg: DictConfig, shard_dir_: Path):
    from mtp.datamodule import MTPDataModule

    return MTPDataModule(str(shard_dir_), **_plain(cfg.data.loader))
