"""Configs compose the way users type them: every option of every config group composes and builds
its objects, a loss registered from a test alone shows up in Table I, and imports point one way."""
import ast
import graphlib
from pathlib import Path

import pytest
import torch
from conftest import ROOT, compose, options, sample_data, train_cfg

CONF = ROOT / "conf"
GROUPS = sorted(str(p.parent.relative_to(CONF)) for p in CONF.glob("**/*.yaml") if p.parent != CONF
                and p.parent.name != "hydra")


CASES = [(g, o) for g in sorted(set(GROUPS)) for o in options(g)]
ADDED = {"ablation", "train_on"}   # appended to a run (+ablation=<name>; +train_on=<row> of a mix)


def build_all(cfg, tmp_path):
    """Every object a run of ``cfg`` builds, as train.py would (no fitting, nothing precomputed)."""
    from mtp.run.builders import build_baseline, build_metrics, build_model, build_trainer, instantiate
    from mtp.run.configs import dataset_spec, source_runs

    for run in source_runs(cfg).values():     # a mix (data=mix): each of its sources
        spec = dataset_spec(run)
        assert spec.hash() and spec.raster.context().size == cfg.raster.size
        source = instantiate(run.data.source)
        assert source.scene_ids()
    metrics = build_metrics(cfg.metrics, cfg)
    assert "trajectory" in metrics
    if cfg.get("baseline") is not None:
        model = build_baseline(cfg.baseline)
        out = model(None, torch.tensor([[10.0, 0.0, 0.0]]))
    else:
        model = build_model(cfg)
        S, C = cfg.raster.size, cfg.raster.channels
        with torch.no_grad():
            out = model.eval()(torch.zeros(1, C, S, S, dtype=torch.uint8), torch.zeros(1, 3))
        assert out["traj"].shape == (1, cfg.modes, cfg.horizon, 2)
    assert out["logits"].shape[1] == (1 if cfg.get("baseline") is not None else cfg.modes)
    # GPU presets (experiment=paper: all devices) are built for two CPU processes here
    devices = {"devices": 2} if cfg.trainer.devices == -1 else {}
    return build_trainer(cfg, accelerator="cpu", **devices)


@pytest.mark.parametrize("group,option", CASES, ids=[f"{g}={o}" for g, o in CASES])
def test_every_option_of_every_group_composes_and_builds(group, option, tmp_path):
    """One composition per option, on the tiny preset where the option leaves room for it."""
    added = group in ADDED                        # not in train.yaml's defaults: a run adds it with +group=
    over = [f"{'+' if added else ''}{group}={option}", f"paths.run_dir={tmp_path}", f"paths.data_dir={tmp_path}/data",
            f"paths.output_dir={tmp_path}/outputs"]   # e.g. logger=mlflow's SQLite store
    if group == "loss/distance":
        over = ["loss=mtp"] + over
    if group not in ("backbone", "experiment", "debug", "raster"):
        over.append("debug=tiny")
    roots = {"av2": sample_data("av2-forecasting"), "waymo": sample_data("womd") / "motion_data_one_scenario.tfrecord",
             "scenarionet": sample_data("nuscenes-scenarionet"), "interaction": sample_data("interaction")}
    mix = group == "data" and option.startswith("mix") or group == "experiment" and option.endswith("_mix")
    source = option.split("_")[0] if group == "experiment" else option     # experiment=interaction_lf
    source = "interaction" if (group, option) == ("experiment", "interpret") else source   # INTERACTION's benchmark
    if group in ("data", "experiment") and source in roots and not mix:     # experiment=interaction: data=interaction
        over.append(f"data.root={roots[source]}")
    if mix or group == "train_on":                                          # the real sources' sample files
        over += [f"paths.sample_data={sample_data('av2-forecasting').parent}"] + (
            ["data=mix_all"] if group == "train_on" else [])
    if group == "trainer" and option == "ddp":
        over.append("trainer.devices=2")
    cfg = compose("train", over)
    if group == "ablation":                       # an ablation names its change in the row label
        assert cfg.label.startswith(f"M={cfg.modes}, ")
    # Options that need an optional package are refused with a clear error where it is missing.
    optional = {("logger", "tensorboard"): ("tensorboard", ModuleNotFoundError, "tensorboard"),
                ("logger", "mlflow"): ("mlflow", ModuleNotFoundError, "mlflow"),
                ("logger", "wandb"): ("wandb", ModuleNotFoundError, "wandb"),
                ("backbone", "timm"): ("timm", ValueError, r"timm/ backbones need timm \(pip install -e '.\[timm\]'\)")}
    if (group, option) in optional:
        package, error, message = optional[group, option]
        try:
            __import__(package)
        except ImportError:
            with pytest.raises(error, match=message):
                build_all(cfg, tmp_path)
            return
    trainer = build_all(cfg, tmp_path)
    if group == "callbacks":
        assert {type(c).__name__ for c in trainer.callbacks} >= {"ModelCheckpoint", "LearningRateMonitor"}


ENTRY_CONFIGS = sorted(p.stem for p in CONF.glob("*.yaml") if p.stem != "train")


def test_every_entry_point_has_its_config():
    scripts = {p.stem for p in (ROOT / "src").glob("*.py")}
    assert scripts - {"report"} <= set(ENTRY_CONFIGS) | {"train"}, scripts   # report.py takes argparse flags


@pytest.mark.parametrize("config_name", ENTRY_CONFIGS)
def test_the_other_entry_configs_compose(config_name, tmp_path):
    from omegaconf import OmegaConf

    from mtp.run.configs import dataset_spec

    raw = OmegaConf.load(CONF / f"{config_name}.yaml")
    extra = ["ckpt_path=x.ckpt"] if OmegaConf.is_missing(raw, "ckpt_path") else []
    extra += {"eval": ["baseline=ukf"], "predict": ["data=synthetic"], "visualize": ["data=synthetic"]}.get(
        config_name, [])
    cfg = compose(config_name, [f"paths.run_dir={tmp_path}", *extra])
    if config_name == "predict":
        assert cfg.out == str(tmp_path) and cfg.format == "parquet" and cfg.evaluation.batch_size == "auto"
    elif config_name == "visualize":
        assert cfg.out == str(tmp_path) and cfg.scene is None and cfg.gif is False
    elif "data" in cfg:
        assert dataset_spec(cfg).hash()


# --- a loss added from this file alone shows up in Table I ----------------------------------------

from mtp.models.losses import Loss  # noqa: E402


class HalfADELoss(Loss):
    """A made-up loss: CE to the closest mode + half its ADE."""

    outputs = ("traj", "logits")

    def forward(self, pred, future, mask=None):
        from mtp.geometry import ade_per_mode

        ade = ade_per_mode(pred["traj"], future, mask)
        best = ade.argmin(dim=1)
        ce = torch.nn.functional.cross_entropy(pred["logits"], best)
        return {"loss": ce + 0.5 * ade.gather(1, best[:, None]).mean(), "best_mode": best}


def test_a_new_loss_needs_a_class_and_a_config_and_shows_up_in_table_1(tmp_path, shared_data_dir):
    from hydra.core.config_store import ConfigStore

    from mtp.evaluation.tables import table1, table2
    from mtp.reporting.report import write_report
    from mtp.run.train import train

    # the config a user would write as conf/loss/half_ade.yaml
    ConfigStore.instance().store(group="loss", name="half_ade",
                                 node={"_target_": f"{__name__}.HalfADELoss", "label": "HalfADE"})
    run = tmp_path / "sweep" / "half_ade"
    # a checkpoint may build only mtp's classes unless the run trusts more (docs/RELIABILITY.md)
    result = train(train_cfg(run, shared_data_dir, "loss=half_ade", "modes=2", "trainer.max_steps=2",
                             "trainer.limit_val_batches=1", "logger=none", "test_after_fit=true",
                             f"trusted_targets=[{__name__}.]"))
    assert result["complete"] and result["test"]["ade"] > 0
    import json

    res = json.loads((run / "metrics.json").read_text())
    assert res["model"]["label"] == "HalfADE M=2" and res["model"]["loss"].endswith("HalfADELoss")
    assert "| HalfADE M=2 |" in table1([(res["model"]["label"], res)])
    assert "| HalfADE M=2 |" in table2([(res["model"]["label"], res)])
    md = write_report(tmp_path / "sweep", tmp_path / "report", figures=False).read_text()
    assert "| HalfADE M=2 |" in md.split("## Table I")[1].split("## Table II")[0]


def test_a_loss_that_asks_for_an_output_the_head_lacks_is_refused():
    class Wants(Loss):
        outputs = ("traj", "logits", "heatmap")

    with pytest.raises(ValueError, match=r"Wants.outputs: the head has no \['heatmap'\]"):
        Wants()


# --- a metric added from this file alone: one class plus one config line ---------------------------

from torchmetrics import Metric  # noqa: E402


class EndSpread(Metric):
    """Mean distance (m) between the end points of the most and least probable modes."""

    def __init__(self):
        super().__init__()
        self.add_state("total", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")
        self.add_state("count", torch.zeros((), dtype=torch.float64), dist_reduce_fx="sum")

    def update(self, traj, logits):
        order = logits.argsort(dim=1)
        b = torch.arange(len(traj))
        self.total += torch.linalg.vector_norm(traj[b, order[:, -1], -1] - traj[b, order[:, 0], -1], dim=-1).sum()
        self.count += len(traj)

    def compute(self):
        return self.total / self.count


def test_a_new_metric_is_a_class_and_one_config_line(tmp_path, shared_data_dir, tiny_ckpt):
    from conftest import eval_cfg

    from mtp.run.evaluate import evaluate

    line = f"+metrics.metrics.end_spread={{_target_: {__name__}.EndSpread}}"
    out = evaluate(eval_cfg(tmp_path / "e", shared_data_dir, f"ckpt_path={tiny_ckpt}", line))
    assert out["results"]["end_spread"] == out["metrics"]["end_spread"] > 0       # in metrics.json and the summary
    assert "trajectory" in out["results"] and out["metrics"]["ade"] > 0             # the others still there


# --- imports point one way -------------------------------------------------------------------------

LAYERS = ["geometry", "hardware", "data", "metrics", "models", "evaluation", "run", "cli", "reporting",
          "commands"]   # bottom to top


def _imports(path: Path, module: str, is_pkg: bool) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")[: len(module.split(".")) - node.level + (1 if is_pkg else 0)]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            out.add(name)
            out.update(f"{name}.{a.name}" for a in node.names)
    return {m for m in out if m.startswith("mtp")}


def _graph() -> dict[str, set[str]]:
    src = ROOT / "src"
    files = {".".join(p.relative_to(src).with_suffix("").parts).removesuffix(".__init__"): p
             for p in (src / "mtp").rglob("*.py")}
    graph = {}
    for name, path in files.items():
        deps = set()
        for imp in _imports(path, name, path.name == "__init__.py"):
            while imp and imp not in files:
                imp = imp.rpartition(".")[0]
            if imp and imp != name:
                deps.add(imp)
        graph[name] = deps
    return graph


def test_no_import_cycle_and_layers_point_down():
    graph = _graph()
    graphlib.TopologicalSorter(graph).prepare()    # raises CycleError on any cycle between modules
    layer = lambda m: LAYERS.index(m.split(".")[1]) if m.count(".") else -1  # noqa: E731  (mtp itself: below all)
    upward = sorted(f"{a} -> {b}" for a, deps in graph.items() for b in deps if layer(b) > layer(a))
    assert not upward, upward
    assert {m.split(".")[1] for m in graph if m.count(".")} <= set(LAYERS)    # every subpackage has a layer


def test_the_pre_commit_lint_passes():
    """The pre-commit hook's check (.pre-commit-config.yaml: ruff at its rev, with pyproject's rules) run over
    the repository with the ruff the test extra pins to the same rev: a commit that skipped the hook fails here."""
    import re
    import shutil
    import subprocess

    hook = (ROOT / ".pre-commit-config.yaml").read_text()
    rev = re.search(r"ruff-pre-commit\s+rev: v([0-9.]+)", hook).group(1)
    assert f'"ruff=={rev}"' in (ROOT / "pyproject.toml").read_text(), "the test extra must pin ruff to the hook's rev"
    exe = shutil.which("ruff")
    assert exe, "ruff is not installed: pip install -e '.[test]'"
    version = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout.split()[-1]
    assert version == rev, f"ruff {version} installed, the hook runs {rev}"
    r = subprocess.run([exe, "check", "--no-fix", "--no-cache", "."], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stdout[-3000:]


def test_configs_keep_to_the_line_limit():
    """conf/ and sweeps/ YAML within the 120 columns ruff holds the code to (ruff reads no YAML)."""
    files = sorted([*(ROOT / "conf").rglob("*.yaml"), *(ROOT / "sweeps").glob("*.yaml")])
    long = [f"{p.relative_to(ROOT)}:{i}" for p in files
            for i, line in enumerate(p.read_text().splitlines(), 1) if len(line) > 120]
    assert not long, long


def test_every_command_is_installed_as_a_script_that_runs_the_same_main():
    """``[project.scripts]``: ``mtp-<command>`` for every ``src/<command>.py``, each naming the ``main`` the
    script runs; installed (``pip install -e .``), ``mtp-eval --help`` answers like ``python src/eval.py
    --help`` and ``mtp-train`` names its runs' folders ``train`` as the script does."""
    import importlib
    import shutil
    import subprocess
    import tomllib

    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    commands = sorted(p.stem for p in (ROOT / "src").glob("*.py"))
    assert sorted(scripts) == sorted(f"mtp-{c.replace('_', '-')}" for c in commands)
    for name, target in scripts.items():
        module, func = target.split(":")
        assert module == f"mtp.commands.{name[4:].replace('-', '_')}"
        assert callable(getattr(importlib.import_module(module), func))
        assert f"from {module} import main" in (ROOT / "src" / f"{module.rsplit('.', 1)[1]}.py").read_text()
    exe = shutil.which("mtp-eval")
    assert exe, "mtp-eval is not on PATH: install the project (pip install -e .)"
    r = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "mtp eval:" in r.stdout and "Config groups" in r.stdout
    r = subprocess.run([shutil.which("mtp-train"), "debug=tiny", "--cfg", "hydra"], capture_output=True, text=True,
                       timeout=60, cwd="/")
    assert r.returncode == 0 and "    name: train\n" in r.stdout, r.stderr[-500:]


@pytest.mark.parametrize("args,says", [
    (["src/train.py", "trainer.precision=bogus"], "error: trainer.precision must be one of"),
    (["src/train.py", "data.store.codec=bogus"], "error: data.store.codec must be one of"),
    (["src/train.py", "model.optimizer.lr=-1"], "error: model.optimizer: Invalid learning rate: -1"),
    (["src/precompute.py", "raster.actor_position=[2,0]"], "error: raster.actor_position"),
    (["src/eval.py", "evaluation.precision=x"], "error: evaluation.precision must be auto, 32 or bf16"),
    (["src/train.py", "no_such_key=1"], "Could not override 'no_such_key'"),
    (["src/train.py", "--help"], "Config groups (group=option):"),
])
def test_mistakes_and_help_answer_before_torch_is_imported(args, says, tmp_path):
    """A mistyped value, an unknown key and --help answer from the composed config alone: no torch and
    no Lightning imported (7-11 s of imports on the project's CPUs; the answer takes about 1 s, docs/
    BENCHMARKS.md). -X importtime lists every module imported; the last line is the answer."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-X", "importtime", *args, f"hydra.run.dir={tmp_path}/h"], cwd=ROOT,
                       capture_output=True, text=True, timeout=120)
    out = r.stdout + r.stderr
    imported = {line.rsplit("|", 1)[-1].strip() for line in r.stderr.splitlines() if line.startswith("import time:")}
    assert says in out, out[-1500:]
    assert not {"torch", "lightning", "torchmetrics"} & imported, sorted({"torch", "lightning"} & imported)
    if args[-1] == "--help":
        assert r.returncode == 0 and len(r.stdout.splitlines()) < 40
        assert "loss/distance: angle, displacement" in r.stdout
    else:
        assert r.returncode in (1, 2) and "Traceback" not in r.stderr
