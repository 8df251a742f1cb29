# ScenarioNet scenario descriptions (nuScenes, and Waymo / AV2 / nuPlan / Lyft as ScenarioNet converts
# them): python src/precompute.py data=scenarionet data.root=<dir>
# <dir>: *.pkl scenario files, or ScenarioNet's dataset folders. Read through a restricted unpickler
# (NumPy arrays and plain containers only). No fixed "now": samples every data.samples.stride steps.
# nuScenes files have no lane connectivity: lane following refuses them.
defaults:
  - _base
  - _self_
name: scenarionet
root: ???
source:
  _target_: mtp.data.sources.scenarionet.ScenarioNetSource
  root: ${..root}   # relative: the same config works as data and as data.sources.<name>
split:
  official: false         # ScenarioNet files carry no split: 3:1:1 by the hash of the scene id
store:
  scenes_per_shard: 8
