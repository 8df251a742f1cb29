"""Data: from a dataset on disk to batches of rasters (every stage below the model).

    source ──► Scene ──► samples ──► raster ──► shards ──► DataModule ──► batch
    sources/    scene     samples    raster     store /     datamodule
                                     (+ lanes,  precompute
                                      candidates)

- :mod:`~mtp.data.sources` read a dataset (or make the built-in world) and give :class:`~mtp.data.scene.Scene`
  objects: world frame, metres, seconds, radians CCW from +x, 10 Hz.
- :mod:`~mtp.data.samples` cuts ``(actor, t)`` samples: state at t, past and future in the actor frame at t
  (origin at the box centroid, +x forward, +y left), maneuver label.
- :mod:`~mtp.data.raster` renders a sample's (S, S, C) uint8 bird's-eye view through a render context
  that owns the raster geometry; :mod:`~mtp.data.lanes` and :mod:`~mtp.data.candidates` add candidate lanes
  for lane-following rasters.
- :mod:`~mtp.data.precompute` renders every sample once into content-hashed, atomically written shards
  (:mod:`~mtp.data.store`) with a manifest; :mod:`~mtp.data.datamodule` streams them as batches of
  ``raster`` uint8 (B, C, S, S), ``state`` (B, 3), ``future`` (B, H, 2), ``future_valid`` (B, H), … .
- :mod:`~mtp.data.augment` mirrors a batch about each actor's heading (training's ``model.mirror``).
"""
