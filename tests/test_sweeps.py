"""Every sweep file (``sweeps/*.yaml``) composes for every job it would launch, as
``python src/train.py -cd sweeps -cn <file>`` expands it: each job's config resolves, its run folder
is its own (a sweep that gave two jobs one folder would skip the second as finished), and the
report groups the jobs into the rows the file means (one label per row, one run per row and seed)."""
import itertools

import pytest
from conftest import ROOT, options
from omegaconf import OmegaConf

SWEEPS = ROOT / "sweeps"
FILES = sorted(p.stem for p in SWEEPS.glob("*.yaml"))


def compose_sweep(name: str, overrides: list[str]):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(SWEEPS), version_base="1.3"):
        return compose(name, overrides=[f"hydra.searchpath=[file://{ROOT / 'conf'}]", *overrides],
                       return_hydra_config=True)


def values(key: str, spec) -> list[str]:
    """The values of one sweeper parameter as Hydra's override grammar reads them: a sweep
    (``a,b``), a ``glob(...)`` over the group's options, or one value."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import Glob

    override = OverridesParser.create().parse_overrides([f"{key}={spec}"])[0]
    if isinstance(override.value(), Glob):
        return override.value().filter(options(key.lstrip("+")))   # +group: an appended group
    if override.is_sweep_override():
        return list(override.sweep_string_iterator())
    return [override.get_value_element_as_str()]


def jobs(name: str) -> list[list[str]]:
    params = compose_sweep(name, []).hydra.sweeper.params or {}
    axes = [[f"{k}={v}" for v in values(k, spec)] for k, spec in params.items()]
    return [list(job) for job in itertools.product(*axes)]


def job_config(name: str, job: list[str]):
    """(the job's config with Hydra's node, its run config resolved as a plain dict without it)."""
    from hydra.core.hydra_config import HydraConfig

    cfg = compose_sweep(name, job)
    HydraConfig.instance().set_config(cfg)   # what resolves ${hydra:runtime.choices.*} in the folder name
    return cfg, OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True)


def test_every_sweep_file_is_found():
    assert {"table1", "table1_cpu", "table1_cpu_seeds", "gap_1s", "resolution_small"} <= set(FILES)


@pytest.mark.parametrize("name", FILES)
def test_sweep_composes_every_job_into_its_own_folder(name):
    folders, rows = {}, {}
    for job in jobs(name):
        cfg, body = job_config(name, job)
        folder = f"{cfg.hydra.sweep.dir}/{cfg.hydra.sweep.subdir}"
        assert folder not in folders, f"{name}: jobs {folders[folder]} and {job} share the folder {folder}"
        folders[folder] = job
        assert cfg.hydra.mode.name == "MULTIRUN", f"{name}: a sweep file runs as a multirun"
        assert cfg.test_after_fit, f"{name}: a sweep row is evaluated on the test split"
        rows.setdefault(body["label"], []).append(body["seed"])
    assert folders
    for label, seeds in rows.items():
        assert len(seeds) == len(set(seeds)), f"{name}: row {label!r} has two runs of one seed {sorted(seeds)}"


@pytest.mark.parametrize("name", FILES)
def test_the_sweep_folder_resolves_before_any_job(name):
    """Hydra's sweeper reads ``hydra.sweep.dir`` once, before any job's Hydra config exists: a ``${hydra:...}``
    there (a group's choice) stopped the launch with a traceback; what varies per job belongs in ``subdir``."""
    from hydra.core.hydra_config import HydraConfig

    cfg = compose_sweep(name, [])
    HydraConfig.instance().cfg = None
    assert str(cfg.hydra.sweep.dir)


def test_resolution_sweep_differs_only_in_the_raster():
    """``resolution_small``: the two jobs are the same STP run on 20 scenes with today's state scale
    but for the raster (0.47 m/px at 128 px against the paper's 0.2 m/px at 300 px, one 60 m view)."""
    cfgs = {dict(j.split("=", 1) for j in job)["ablation"]: job_config("resolution_small", job)[1]
            for job in jobs("resolution_small")}
    coarse, fine = cfgs["both_small"], cfgs["fine_small"]
    assert (coarse["raster"]["size"], fine["raster"]["size"]) == (128, 300)
    assert coarse["raster"]["size"] * coarse["raster"]["resolution"] == pytest.approx(
        fine["raster"]["size"] * fine["raster"]["resolution"])
    assert coarse["data"]["max_scenes"] == fine["data"]["max_scenes"] == 20
    assert coarse["model"]["state_scale"] == fine["model"]["state_scale"] == [1.0, 1.0, 1.0]
    for key in ("loss", "backbone", "trainer", "seed", "modes"):
        assert coarse[key] == fine[key], key
