"""Objects over time: the one type every track-holding record (scene objects, traffic rollouts, recorded worlds)
is, so the nine fields are declared once and cut in one place."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import ClassVar

import numpy as np

from evalkit.core.geometry import box_corners
from evalkit.core.types import AgentType

TRACK_FIELDS = ("ids", "types", "length_m", "width_m", "x", "y", "heading", "speed", "valid")


@dataclass(frozen=True)
class Tracks:
    """N objects over T samples. ``x``, ``y`` [m] are box centres, ``heading`` [rad], ``speed`` [m/s] along the
    heading, ``valid`` marks the samples where the object exists; all (N, T). ``length_m``, ``width_m`` (N,) are box
    sizes. The frame is the one the holder says (the world frame everywhere but in highway-env's recording)."""

    ids: tuple[str, ...]
    types: tuple[AgentType, ...]
    length_m: np.ndarray
    width_m: np.ndarray
    x: np.ndarray
    y: np.ndarray
    heading: np.ndarray
    speed: np.ndarray
    valid: np.ndarray

    PER_OBJECT: ClassVar[tuple[str, ...]] = ("length_m", "width_m")
    """(N,) array fields; a subclass adds its own."""
    PER_SAMPLE: ClassVar[tuple[str, ...]] = ("x", "y", "heading", "speed", "valid")

    @property
    def num_objects(self) -> int:
        return len(self.ids)

    def track_fields(self) -> dict:
        """The nine track fields by name (to build another holder of the same tracks)."""
        return {name: getattr(self, name) for name in TRACK_FIELDS}

    def subset(self, objects=None, steps: slice | None = None):
        """The same holder (every other field kept) with only ``objects`` (a boolean mask or indices, default all)
        and only the samples ``steps`` (a slice, default all); arrays are fresh contiguous copies."""
        idx = np.arange(self.num_objects) if objects is None else np.asarray(objects)
        if idx.dtype == bool:
            idx = np.flatnonzero(idx)
        cols = slice(None) if steps is None else steps
        changes = {"ids": tuple(self.ids[i] for i in idx), "types": tuple(self.types[i] for i in idx)}
        changes.update({f: np.ascontiguousarray(getattr(self, f)[idx]) for f in self.PER_OBJECT})
        changes.update({f: np.ascontiguousarray(getattr(self, f)[idx][:, cols]) for f in self.PER_SAMPLE})
        return replace(self, **changes)

    def corners(self) -> np.ndarray:
        """(N, T, 4, 2) box corners in the tracks' frame."""
        return box_corners(self.x, self.y, self.heading, self.length_m[:, None], self.width_m[:, None])
