# How an evaluation runs (eval.py and test_after_fit). What is evaluated: ckpt_path / baseline, split.
batch_size: auto    # auto: 32 on a CPU (its forward pass is memory-bound: 2.6x the samples/s of 256 there,
                    # docs/BENCHMARKS.md "Evaluation"), 256 on a GPU | a number of samples
num_workers: ${oc.select:data.loader.num_workers,2}
accelerator: ${oc.select:trainer.accelerator,auto}   # auto | cpu | gpu/cuda
precision: auto     # auto: bf16 where the device computes it natively (CUDA with bf16; a CPU with AVX-512 BF16
                    # or AMX), else 32 (mtp.hardware) | 32 | bf16: backbone under bf16 autocast, head in fp32;
                    # bf16 on a CPU without it is emulated and several times slower (docs/BENCHMARKS.md)
channels_last: true # memory layout for the backbone at inference (the same model; faster on CPU)
fold_batch_norm: true   # predict with batch norm folded into the convolutions (the same function up to float
                        # rounding; faster on CPU: docs/BENCHMARKS.md, mtp.models.fusion); false: as trained
progress: ${oc.select:trainer.enable_progress_bar,true}
group_by: null      # a regular expression on each sample's scene id whose first group names its group: every group
                    # is also scored on its own in the same pass (groups/<group>/, metrics.json "groups"); e.g.
                    # INTERACTION's locations: '^(.+)_[0-9]+@[0-9]+$' (mtp.data.sources.interaction.LOCATION_OF_SCENE)
lane_fallback: cv   # lane-following checkpoints: who predicts actors without a candidate lane,
                    # cv | ukf | <MTP checkpoint trained on the LF raster setup without the lane layer>
report:             # the results page: report.html beside metrics.json (mtp.evaluation.page)
  samples: true     # samples.parquet (every sample's numbers) and the pictures of a bounded set, for the page
  pictures_per_slice: 3   # per group, maneuver and speed band: the N worst, the N best and N at random
  world: true       # the drawn samples also in the world frame on the map (their scenes read again: only data the
                    # command names; none for a checkpoint's own data config)
  html: true        # report.html (a self-contained page; python src/report.py <folder> --html makes it later)
