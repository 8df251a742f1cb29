"""Evaluation: one predictor on one split in, ``metrics.json`` + ``tables.md`` + ``calibration.png`` out.

- :mod:`~mtp.evaluation.loop`: :func:`evaluate_model` (the one evaluation routine, used by ``eval.py``
  and test-after-fit) and :func:`run_inference`.
- :mod:`~mtp.evaluation.tables`: the paper's Table I / II cells and Markdown, from ``metrics.json``
  results (reused by :mod:`mtp.reporting` across runs).
- :mod:`~mtp.evaluation.plots`: the calibration figure.
- :mod:`~mtp.evaluation.pictures`: predictions drawn on rasters (grids) and on world-frame scenes
  (PNG, animated GIF).

It knows nothing of checkpoints or configs: :mod:`mtp.run` builds the predictor, the DataModule and
the metrics and hands them over.
"""
from mtp.evaluation.loop import evaluate_model, run_inference  # noqa: F401
