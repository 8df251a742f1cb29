"""Reporting: across runs. A sweep folder's evaluations in, the paper's tables and figures out.

- :mod:`~mtp.reporting.runs`: a sweep's runs and their ``report`` settings.
- :mod:`~mtp.reporting.report`: Tables I / II in Markdown and LaTeX, the paper's numbers beside ours.
- :mod:`~mtp.reporting.figures`: calibration, the effect of M, two modes vs one, lane following
  (they run the checkpoints, through :func:`mtp.run.builders.load_model`).
- :mod:`~mtp.reporting.paper`: the numbers the paper published.
- :mod:`~mtp.reporting.examples`: the README's example grid (drawing: :mod:`mtp.evaluation.pictures`).

The top layer: it may use every other one, and nothing imports it.
"""
