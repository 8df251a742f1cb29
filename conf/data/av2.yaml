# Argoverse 2 Motion Forecasting: python src/precompute.py data=av2 data.root=<dir>
# <dir> holds train/ val/ test/ scenario folders, or scenario folders directly.
defaults:
  - _base
  - _self_
name: av2
root: ???
source:
  _target_: mtp.data.sources.av2.AV2Source
  root: ${..root}   # relative: the same config works as data and as data.sources.<name>
split:
  official: true          # train/ val/ test/ folders keep their split; others are split 3:1:1
store:
  scenes_per_shard: 64
