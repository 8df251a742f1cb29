# Every source at once: the built-in world, Argoverse 2, Waymo Open Motion, nuScenes (ScenarioNet) and INTERACTION,
# the real ones at paths.datasets.* (the sample files by default). The cross-dataset matrix
# (sweeps/cross_dataset.yaml) trains on one of them at a time (data.train_on) and evaluates on all.
defaults:
  - mix
  - waymo@sources.waymo
  - scenarionet@sources.scenarionet
  - interaction@sources.interaction
  - _self_
name: mix_all
sources:
  waymo:
    weight: null
    root: ${paths.datasets.waymo}
  scenarionet:
    weight: null
    root: ${paths.datasets.scenarionet}
  interaction:
    weight: null
    root: ${paths.datasets.interaction}
