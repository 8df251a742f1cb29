csv:
  _target_: mtp.run.csv_log.CSVLogger   # Lightning's, continuing metrics.csv on resume
  save_dir: ${paths.run_dir}
  name: ""
  version: ""
