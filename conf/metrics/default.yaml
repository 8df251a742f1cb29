# The evaluation metrics, shared by validation (val/<key> logs) and evaluation (metrics.json
# results.<name>). A new metric: one class + one line here (see mtp/metrics/__init__.py).
_target_: torchmetrics.MetricCollection
_convert_: all          # a plain dict of metrics (MetricCollection refuses a DictConfig)
compute_groups: false
metrics:
  trajectory:                   # Table I / II errors, leaderboard metrics (the tables read this entry)
    _target_: mtp.metrics.TrajectoryMetrics
    horizon: ${horizon}
    min_prob: 0.2               # the paper's mode filter: modes below it are not scored
    ks: [1, 6]                  # minADE_k / minFDE_k / miss rate / brier-minFDE_k, k capped at M
    miss_threshold_m: 2.0
  interpret:                    # INTERACTION's benchmark (INTERPRET): min_ade_K, min_fde_K, interpret_miss_rate_K
    _target_: mtp.metrics.InterpretMetrics
    ks: [1, 6]                  # K most confident modes (fewer if the model has fewer); the miss rate needs
                                # the truth's heading and speed (data.samples.future_state=true)
  mode_calibration:             # the paper's calibration figure, with the model's own distance
    _target_: mtp.metrics.ModeCalibration
    distance: ${oc.select:loss.distance,null}
    bins: 10
    temperature_steps: 33         # softmax(logits / T) scored too, for 33 T 2^(1/8) apart over the range (0: none);
    temperature_range: [0.25, 4.0]  # mode_temperature: the T of least NLL (the value model.mode_temperature wants)
  maneuver_calibration:
    _target_: mtp.metrics.ManeuverCalibration
    bins: 10
    turn_threshold_deg: ${data.samples.turn_threshold_deg}
  difficulty:                   # errors by how badly constant velocity does (UniTraj's Kalman difficulty)
    _target_: mtp.metrics.DifficultySlices
    edges: [2.0, 5.0, 10.0]     # metres of the CV rollout's final displacement error: <2, 2-5, 5-10, >=10
    min_prob: ${..trajectory.min_prob}
