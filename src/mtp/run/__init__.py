"""Run: orchestration of one training or evaluation, from a composed config to its outputs.

- :mod:`~mtp.run.builders`: every factory (model from config or checkpoint, data, trainer,
  baselines, metrics); the only place a config becomes objects.
- :mod:`~mtp.run.train`: precompute if needed, fit (resume, skip finished runs), test the checkpoint.
- :mod:`~mtp.run.evaluate`: a checkpoint or a baseline on a split, through :func:`mtp.evaluation.evaluate_model`.
- :mod:`~mtp.run.checkpoints`: checkpoints read as data, their configs allow-listed.
- :mod:`~mtp.run.predict`: predictions for any scene (the ``Predictor`` API, ``predict.py``).
- :mod:`~mtp.run.export`: ONNX / TorchScript files of a checkpoint.
- :mod:`~mtp.run.visualize`: a scene's predictions drawn in the world frame (``visualize.py``).
- :mod:`~mtp.run.callbacks`: the validation pictures logged during training.

The entry points in ``src/`` compose the config with Hydra, set ``paths.run_dir`` and call these;
nothing below them reads Hydra's global state.
"""
