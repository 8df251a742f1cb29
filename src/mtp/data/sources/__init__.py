"""Scene sources: a dataset on disk (or the built-in world) in, :class:`~mtp.data.scene.Scene` out.

Every source subclasses :class:`SceneSource` (``name``, ``dt``, ``scene_ids()``, ``load(id)``,
optionally ``official_split(id)``) and is built from its ``conf/data/<name>.yaml`` by
``instantiate(cfg.data.source)``. Built in: :mod:`~mtp.data.sources.synthetic` (a procedural town,
simulated traffic and a tracker: :mod:`~mtp.data.sources.town`, :mod:`~mtp.data.sources.traffic`) and
:mod:`~mtp.data.sources.av2` (Argoverse 2 Motion Forecasting). Submodules are imported on demand, so
reading one dataset never imports another's dependencies.
"""
from mtp.data.sources.base import SceneSource

__all__ = ["SceneSource"]
