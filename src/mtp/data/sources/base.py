"""The source protocol: what every dataset reader (and the built-in world) implements."""
from __future__ import annotations

from abc import ABC, abstractmethod

from mtp.data.scene import Scene


class SceneSource(ABC):
    """A dataset as a list of scenes. Subclasses set ``name`` (the ``Scene.source`` they produce)
    and ``dt`` (seconds per step, 0.1), and implement :meth:`scene_ids` and :meth:`load`.

    Sources are pickled into precompute and loader worker processes: keep their state small
    (paths and settings, not loaded scenes).
    """

    name: str = ""
    dt: float = 0.1
    # Scene track fields -> the source's own names for them ({"heading": "state.heading"}): validation
    # names both where a value is bad, and the manifest counts drops under the source's names.
    track_fields: dict[str, str] = {}

    @abstractmethod
    def scene_ids(self) -> list[str]:
        """Every scene id, sorted."""

    @abstractmethod
    def load(self, scene_id: str) -> Scene:
        """One scene in the world frame (see :mod:`mtp.data.scene`)."""

    def skipped(self) -> dict[str, str]:
        """Scenes the source found on disk but cannot offer (e.g. a scenario folder without its
        parquet), with why; precompute counts them in the manifest (``skipped_scenes``)."""
        return {}

    def accounting(self) -> dict:
        """What the source's files hold beyond its scenes, for the manifest (``source``): where a
        unit larger than a scene can fail whole (a recording of many windows), ``{"unit": "recordings",
        "found": n, "skipped": {id: reason}, ...}``, so the failed fraction is counted in that unit.
        {} (default): scenes are the unit."""
        return {}

    def official_split(self, scene_id: str) -> str | None:
        """``train`` / ``val`` / ``test`` where the dataset's own layout assigns the scene a split
        (kept with ``data.split.official=true``); None to let precompute split it 3:1:1."""
        return None


def duplicate_rows(ids: list[str], rows_per_track: int) -> dict[int, int]:
    """{track row: duplicated rows} for track ids that occur more than once (each occurrence counts
    its ``rows_per_track`` states: none of them can be told apart from the other track's)."""
    seen: dict[str, list[int]] = {}
    for i, tid in enumerate(ids):
        seen.setdefault(str(tid), []).append(i)
    return {i: rows_per_track for rows in seen.values() if len(rows) > 1 for i in rows}
