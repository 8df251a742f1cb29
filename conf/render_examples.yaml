# python src/render_examples.py [out=docs/img/rasters.png] [raster=cpu]
# A grid of example rasters from the synthetic world (a left turn, straight, a right turn)
# and the real samples (Argoverse 2, Waymo Open Motion, nuScenes via ScenarioNet, INTERACTION), ground-truth
# future drawn in green through the render context.
defaults:
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - _self_

horizon: 60
per_maneuver: 2   # synthetic examples of each maneuver
av2_root: ${paths.sample_data}/av2-forecasting   # skipped when missing
av2_examples: 4   # scenarios; the test-split one has no future and is skipped
womd_root: ${paths.sample_data}/womd/motion_data_one_scenario.tfrecord   # skipped when missing
womd_examples: 3  # the fastest actors of the scenario
nuscenes_root: ${paths.sample_data}/nuscenes-scenarionet                 # skipped when missing
nuscenes_examples: 3
interaction_root: ${paths.sample_data}/interaction   # skipped when missing (needs lanelet2)
interaction_examples: 3   # one per location of the sample: its sharpest turn
cols: 3
out: ${paths.root_dir}/docs/img/rasters.png
