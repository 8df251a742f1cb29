# python src/precompute.py [data=av2 data.root=<dir>] [raster=cpu] [workers=N] [verify=true] [overwrite=true]
defaults:
  - paths: default
  - hydra: default
  - data: synthetic
  - raster: paper
  - _self_

horizon: 60     # H: future steps at 10 Hz (the paper: 6 s)
workers: 2      # rendering processes
overwrite: false  # delete the dataset folder and rebuild it
verify: false     # check every shard's bytes against its CRCs (and the manifest against the shards);
                  # re-render exactly the bad or missing shards
