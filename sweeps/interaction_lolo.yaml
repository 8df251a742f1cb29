# Leave one location out (docs/RESULTS.md, "New places: leave one location out"): experiment=interaction
# trained on six of the seven INTERACTION training locations, the seventh never trained or validated on
# (every recording of it in the test split, +data.source.unseen_locations); test_after_fit scores every location on its
# own (evaluation.group_by),
# so a run's groups/<left-out location>/ is a new place and the other six are its own test recordings. The
# three held-out locations stay unread. Seven runs a seed; the baselines on the same splits with baseline=cv|ukf:
#   python src/train.py -cd sweeps -cn interaction_lolo paths.datasets.interaction=<dir> [seed=1]
#   python src/train.py -cd sweeps -cn interaction_lolo paths.datasets.interaction=<dir> baseline=cv
# A screen (docs/RESULTS.md): one epoch a run (the cosine over it), two runs at once on one thread each:
#   python src/train.py -cd sweeps -cn interaction_lolo paths.datasets.interaction=<dir> trainer.max_epochs=1 \
#     hydra/launcher=joblib hydra.launcher.n_jobs=2 threads=1 workers=1
# Each left-out location has its own split, so its own shards (about 1.4 GB, 5 min of one core); an arm=... of a
# model setting reuses them.
# The table (per left-out location: ratio to CV and the UKF, mode ECE there, error on the six it saw):
#   python src/report.py lolo outputs/sweeps/interaction_lolo
# and the same runs on the real sample sources they never saw (AV2, WOMD, nuScenes):
#   python src/report.py transfer --group "leave one out=outputs/sweeps/interaction_lolo/mtp-seed*/*"
defaults:
  - train
  - override /experiment: interaction
  - _self_

test_after_fit: true
label: without ${data.source.unseen_locations}   # the row; the folder says which model (<arm>-seed<k>, or a baseline)
arm: mtp        # a lever's A/B: arm=<name> and its overrides (arm=mirror model.mirror=0.5; arm=rotate5
                # model.rotate_deg=5; arm=crosswalks50 model.layer_dropout.crosswalks=0.5) run into <name>-seed<k>/;
                # python src/report.py lolo <sweep> --arm mirror --against mtp pairs them with the plain runs
data:
  root: ${paths.datasets.interaction}
evaluation:
  group_by: '^(.+)_[0-9]+@[0-9]+$'

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${paths.output_dir}/sweeps/interaction_lolo
    # per job (a group's choice is known only there): <arm or baseline>-seed<k>/<left-out location>
    subdir: ${mtp_or:${hydra:runtime.choices.baseline},${arm}}-seed${seed}/${data.source.unseen_locations}
  sweeper:
    params:
      +data.source.unseen_locations: >-
        DR_DEU_Roundabout_OF,DR_USA_Intersection_EP0,DR_USA_Intersection_EP1,DR_USA_Intersection_GL,
        DR_USA_Intersection_MA,DR_USA_Roundabout_EP,DR_USA_Roundabout_FT
