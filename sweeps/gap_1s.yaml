# Issue 15: why the learned rows do not beat the tracker at 1 s. The CPU sweep's STP row (M = 1,
# 2 epochs of cpu_small) with one thing changed at a time (conf/ablation/): the head's inputs
# (state only, raster only), the state normalisation (unscaled), and, on one seed, training length
# (6 epochs); the raster resolution was measured with today's defaults (sweeps/resolution_small.yaml).
# The unchanged STP row is the sweep's base (same config as table1_cpu_seeds' STP row then; its runs
# are kept in outputs/sweeps/gap_1s/stp_scaled-seed<k>); docs/RESULTS.md has the commands and results. The finding
# (unscaled state closes the gap) made (1, 1, 1) the model default on 2026-12-15; this file keeps the
# diagnosis as it was run.
#   python src/train.py -cd sweeps -cn gap_1s                   # inputs and normalisation, seeds 0, 1, 2
#   python src/train.py -cd sweeps -cn gap_1s 'hydra.sweeper.params.ablation="long"' \
#     hydra.sweeper.params.seed=0                               # training length (quote a list of several)
#   python src/report.py outputs/sweeps/gap_1s
defaults:
  - table1_cpu_seeds
  - _self_
  - ablation: null      # after _self_: an ablation may change the state scale below

model:
  state_scale: [10.0, 2.0, 0.5]   # the diagnosis' base: the model default until 2026-12-15 (raw_state: 1, 1, 1)

hydra:
  sweep:
    dir: ${paths.output_dir}/sweeps/gap_1s
    subdir: ${hydra:runtime.choices.ablation}-m${modes}-seed${seed}
  sweeper:
    params:
      method: stp
      ablation: state_only,raster_only,raw_state
