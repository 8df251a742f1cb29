# python src/render_examples.py [out=docs/img/rasters.png] [raster=cpu]
# A grid of example rasters from the synthetic world (a left turn, straight, a right turn)
# and Argoverse 2, ground-truth future drawn in green through the render context.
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
out: ${paths.root_dir}/docs/img/rasters.png
