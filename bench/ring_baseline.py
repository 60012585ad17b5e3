"""The ring tests as they were before the slab index (:class:`evalkit.metrics.shapes.RingSet`): one Python call per ring
whose bounding box meets the points, every point against every edge of that ring. The peer of the dense-map case in
``bench/scoring.py``: :func:`per_ring_layers` gives a scene's layers with these tests in place of the index."""

from __future__ import annotations

import copy

import numpy as np

from evalkit.metrics.context import MapLayers
from evalkit.metrics.shapes import points_in_ring


class _PerRing:
    """Stands in for a :class:`~evalkit.metrics.shapes.RingSet`: the same ``contains``, ring by ring."""

    def __init__(self, rings):
        self.rings = rings
        self.boxes = np.array([[r.min(axis=0), r.max(axis=0)] for r in rings]).reshape(len(rings), 2, 2)

    def __len__(self) -> int:
        return len(self.rings)

    def contains(self, points: np.ndarray) -> np.ndarray:
        out = np.zeros((len(self.rings),) + points.shape[:-1], dtype=bool)
        if not self.rings:
            return out
        flat = points.reshape(-1, 2)
        lo, hi = flat.min(axis=0), flat.max(axis=0)
        overlapping = np.all(self.boxes[:, 1] > lo, axis=1) & np.all(self.boxes[:, 0] < hi, axis=1)
        for k in np.flatnonzero(overlapping):
            out[k] = points_in_ring(points, self.rings[k])
        return out


def per_ring_layers(layers: MapLayers) -> MapLayers:
    out = copy.copy(layers)
    for rings, name in (
        (layers.lane_rings, "lane_set"),
        (layers.drivable_rings, "drivable_set"),
        (layers.intersection_rings, "intersection_set"),
    ):
        object.__setattr__(out, name, _PerRing(rings))
    return out
