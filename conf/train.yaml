# python src/train.py loss=mtp_angle modes=3 [experiment=cpu_small] [trainer=ddp trainer.devices=N]
defaults:
  - _self_             # first, so that method= and experiment= can set modes, label and the rest
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - backbone: mobilenetv2_100
  - model: default
  - loss: mtp_angle
  - metrics: default   # validation and test_after_fit
  - evaluation: default
  - baseline: null     # ukf | cv: nothing to fit, evaluated on the test split (method=ukf)
  - trainer: default
  - logger: csv
  - callbacks: default
  - experiment: null
  # a row of the paper's Table I (loss + modes + label, or ukf; see sweeps/), after experiment= so that the row
  # asked for wins over a preset's own (experiment=interpret method=stp is M = 1)
  - method: null
  - hparams_search: null   # mtp_optuna: an Optuna search over this run's settings (pip install -e '.[search]')
  - debug: null       # tiny: the tests' preset (tiny world, 64 px rasters, tiny backbone, CPU), applied last

hydra:
  # Hydra's record of the run is staged here and moves to .hydra/ only once the training is known to run
  # (a refused command leaves the folder's record as it was: mtp.run.record)
  output_subdir: .hydra-staged-${mtp_pid:}

task_name: train
modes: 3        # M; modes=1 is the single-trajectory predictor (STP)
horizon: 60     # H: future steps at 10 Hz (6 s)
protocol: null  # a benchmark's sample rules, carried by the checkpoint to any data (experiment=interpret)
seed: 0         # model init, shuffling, dropout; recorded in the run config and checkpoint
label: ${loss.label} M=${modes}   # the row name in tables and figures (method/*.yaml set the paper's)
report:         # how the run shows up in a sweep report (src/report.py)
  order: 100    # rows sorted by it, then by label (method/*.yaml: the paper's Table I order)
  table2: true  # a row of Table II (per-maneuver displacement)
  figures: 1    # preference for the trajectory figures: per M the highest wins; 0 never
workers: 2      # precompute processes, if the shards are missing
threads: null   # CPU threads of this process (torch.set_num_threads; null: torch's default, one a core).
                # Two sweep jobs at once on 2 cores: hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1
                # (1.24x the samples/s of one job on both cores: docs/BENCHMARKS.md)
overwrite: false
ckpt_path: null # resume: path to a last.ckpt
init_from: null # fine-tune: start from another run's weights only (fresh optimizer, schedule and step;
                # the head re-initialised where its shape differs), e.g. trained on another source
# modules besides mtp whose classes a checkpoint may build at its extension points, e.g. [my_pkg.] (docs/RELIABILITY.md)
trusted_targets: []
test_after_fit: false
