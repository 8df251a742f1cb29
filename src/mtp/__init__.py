"""mtp — multimodal trajectory prediction from bird's-eye-view rasters (Cui et al., ICRA 2019).

The map, in the order the data flows (each stage's subpackage docstring has its contract)::

    scene ──► samples ──► raster ──► shards ──► DataModule ──► LightningModule ──► metrics ──► report
    data.sources  data.samples  data.raster  data.store   data.datamodule  models.module   metrics     reporting
    data.scene                  data.lanes   data.precompute               (backbones,     evaluation
                                data.candidates                            head, losses,
                                                                           baselines, LF)

Layers, each importing only the ones below it (``python ../shared/tools/import_graph.py src/mtp
--packages`` finds no cycle)::

    src/*.py            thin Hydra entry points (train, eval, predict, export, precompute, report, render_examples)
    mtp.cli             entry-point helpers: Hydra wiring, one-line errors
    mtp.reporting       across runs: the sweep report, the paper's figures and published numbers
    mtp.run             orchestration: builders (every factory), checkpoints, train, evaluate, predict, export
    mtp.evaluation      one evaluation: the loop, metrics.json, Table I/II builders, calibration plot
    mtp.models          backbones, head, losses, LightningModule, baselines, lane following
    mtp.metrics         distances, trajectory metrics, calibration (torchmetrics)
    mtp.data            scene, sources, samples, raster, lanes, store, precompute, datamodule
    mtp.hardware        CPU model and flags, native bf16, precision auto
    mtp.geometry        frames, transforms, trajectory math

Extending (docs/ARCHITECTURE.md): a loss is one class + ``conf/loss/<name>.yaml``; a data source one
module + ``conf/data/<name>.yaml``; a metric one class + one line in ``conf/metrics/default.yaml``;
a backbone one registered function + ``conf/backbone/<name>.yaml``.
"""
