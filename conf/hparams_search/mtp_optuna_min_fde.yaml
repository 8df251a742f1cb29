# @package _global_
# The same search (mtp_optuna.yaml) against the leaderboards' objective: min FDE over the k = 6 most
# probable modes (k capped at M, so val/min_fde_3 for M = 3), with the constant-velocity prior on
# (model.kinematic_prior=cv: the modes are offsets from the CV rollout; fan_speed spreads them):
#   python src/train.py hparams_search=mtp_optuna_min_fde experiment=cpu_small
defaults:
  - mtp_optuna

optimized_metric: val/min_fde_${modes}
model:
  kinematic_prior: cv

hydra:
  sweep:
    dir: ${paths.output_dir}/search/mtp_optuna_min_fde
  sweeper:
    study_name: mtp_optuna_min_fde
