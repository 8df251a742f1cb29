# @package _global_
# Hyperparameter search with Optuna through Hydra's sweeper (pip install -e '.[search]'):
#   python src/train.py hparams_search=mtp_optuna experiment=cpu_small
#   python src/train.py hparams_search=mtp_optuna hydra.sweeper.n_trials=50 hydra.sweeper.storage=postgresql://…
#   python src/report.py outputs/search/mtp_optuna --search        # the trials' table and figure
# TPE (seed 0) minimises `optimized_metric`, the last validation's value of each trial. The study lives
# in an SQLite file in the search folder (or any SQLAlchemy URL: hydra.sweeper.storage=…): a second
# launch of the same command continues it (n_trials more, the earlier ones kept), and parallel
# launches or workers (hydra/launcher=joblib, slurm_ddp) share it. Each trial trains in its own
# folder, named by a hash of its overrides. The best trial's overrides land in
# <search>/optimization_results.yaml and are printed. docs/TRAINING.md, "Hyperparameter search".
defaults:
  - override /hydra/sweeper: optuna

optimized_metric: val/at_6s     # the paper's selected mode @6s (m) on the validation split; or val/min_fde_3, ...
test_after_fit: false           # trials are compared on validation; test the winner once, by hand

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.output_dir}/search/mtp_optuna
    subdir: trial-${mtp_hash:${hydra.job.override_dirname}}
  sweeper:
    storage: ${mtp_sqlite:${hydra.sweep.dir}/optuna.db}   # or any SQLAlchemy URL (postgresql://user@host/db)
    study_name: mtp_optuna
    direction: minimize         # every val/* error and miss rate: lower is better
    n_trials: 20                # this launch's trials (a relaunch adds as many)
    n_jobs: 1                   # trials per batch (parallel with hydra/launcher=joblib)
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: ${mtp_study_seed:${hydra.sweeper.storage},${hydra.sweeper.study_name},0}   # 0 + the trials already run
      n_startup_trials: 5       # random trials before TPE models the objective
    params:
      model.optimizer.lr: tag(log, interval(1e-4, 3e-3))
      +model.optimizer.weight_decay: tag(log, interval(1e-7, 1e-3))
      model.scheduler.gamma: interval(0.7, 0.99)              # the learning rate's decay per step_size steps
      model.head.hidden.0: choice(128, 256, 512, 1024)        # the head's width
      loss.alpha: tag(log, interval(0.25, 4.0))              # regression vs classification (MTP losses)
      loss.distance.threshold_deg: interval(2.0, 15.0)       # the angle distance's threshold (loss=mtp_angle)
      model.head.fan_speed: interval(0.0, 10.0)              # the modes' initial spread (m/s)
