# MLflow (pip install -e '.[mlflow]'): logger=mlflow, or beside the CSV log: 'logger=[csv,mlflow]'.
# Params: the resolved run config; metrics: every train/ val/ log and, after test_after_fit, the test
# metrics of metrics.json (test/<key>); artifacts: the checkpoints, metrics.json, tables.md and the
# validation pictures. A resumed run continues the same MLflow run (its id in <run>/trackers.json).
# View: mlflow ui --backend-store-uri sqlite:///outputs/mlflow.db (docs/TRAINING.md, trackers).
mlflow:
  _target_: lightning.pytorch.loggers.MLFlowLogger
  experiment_name: mtp
  run_name: ${label}
  tracking_uri: sqlite:///${paths.output_dir}/mlflow.db   # any MLflow URI: http(s)://server:5000, databricks, ...
  artifact_location: ${paths.output_dir}/mlflow-artifacts  # where a new experiment keeps its artifacts
  log_model: false        # the checkpoints are logged as artifacts by mtp at the end of the run
  run_id: null            # set from <run>/trackers.json when a run resumes
