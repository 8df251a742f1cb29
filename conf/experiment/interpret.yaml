# @package _global_
# INTERACTION's benchmark protocol (the INTERPRET challenge, single-agent track): 1 s observed (10 frames:
# the 9 steps before t and t itself), the next 3 s (H = 30) predicted, vehicles fully observed over the 4 s,
# K = 6 modes ordered by probability; scored by min_ade_6 / min_fde_6 / interpret_miss_rate_6
# (mtp.metrics.interpret). The paper's MTP-angle with M = K = 6 at the CPU size, trained on the train
# recordings of the seven INTERACTION training locations, tested on their test recordings:
#   python src/train.py experiment=interpret data.root=<dir> test_after_fit=true
#   python src/train.py experiment=interpret data.root=<dir> baseline=cv    (baseline=ukf; method=stp, loss=mtp_disp)
# A checkpoint carries its protocol (protocol.samples below): eval.py / predict.py ckpt_path=... data=interaction
# data.root=... cut and score its samples the same way; predict.py format=interpret writes the submission.
defaults:
  - interaction
  - override /model/scheduler: step   # x0.9 every 2,000 steps: what its results were trained with
  - _self_
protocol:                 # what a checkpoint applies to any data config it is evaluated or predicts on
  name: interpret
  samples:
    stride: 10                    # one case per vehicle and second (the cases eval scores and predict submits)
    history_steps: 9              # + the step at t: the 10 observed frames
    require_full_history: true    # targets fully observed over the 1 s ...
    require_full_future: true     # ... and the 3 s
    future_state: true            # the truth's heading and speed (the miss rate's rotation and threshold)
horizon: 30
modes: 6
callbacks:
  checkpoint:
    monitor: val/interpret_min_fde_6   # the benchmark's metric picks the epoch (the paper's selected-mode ADE need
                                       # not fall with it at K = 6: it did not for one seed of three)
evaluation:
  group_by: '^(.+)_[0-9]+@[0-9]+$'   # every location on its own too (interaction.LOCATION_OF_SCENE)
data:
  samples:
    stride: ${protocol.samples.stride}
    history_steps: ${protocol.samples.history_steps}
    require_full_history: ${protocol.samples.require_full_history}
    require_full_future: ${protocol.samples.require_full_future}
    future_state: ${protocol.samples.future_state}
trainer:
  max_epochs: 2           # the benchmark's table was trained 2 epochs (experiment=interaction's before it moved to 6)
model:
  scheduler:
    step_size: 2000
