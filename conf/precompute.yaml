# python src/precompute.py [data=av2 data.root=<dir>] [raster=cpu] [workers=N] [verify=true] [overwrite=true]
#   [slice=i/n: task i of n of a cluster array renders its shards; a run without slice= then writes the manifest]
defaults:
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - _self_

horizon: 60     # H: future steps at 10 Hz (the paper: 6 s)
workers: 2      # rendering processes
overwrite: false  # remove the dataset's own files (never anything else) and rebuild it
verify: false     # check every shard's bytes against its CRCs (and the manifest against the shards);
                  # re-render exactly the bad or missing shards
slice: null       # 'i/n' (from 0): this task's shards only, no manifest (docs/DATA.md, precompute on a cluster)
