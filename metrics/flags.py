"""Per-step ego-area flags shared by several metrics (``shared/specs/epdms.md`` §2.0), over proposals and steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrics.context import MapLayers
from metrics.shapes import points_in_ring


@dataclass(frozen=True)
class EgoAreaFlags:
    """(P, T) booleans."""

    multiple_lanes: np.ndarray
    non_drivable_area: np.ndarray
    oncoming_traffic: np.ndarray
    center_in_intersection: np.ndarray
    rear_axle_in_intersection: np.ndarray

    def take(self, idx: np.ndarray) -> EgoAreaFlags:
        """The flags of the proposals ``idx``."""
        return EgoAreaFlags(self.multiple_lanes[idx], self.non_drivable_area[idx], self.oncoming_traffic[idx],
                            self.center_in_intersection[idx], self.rear_axle_in_intersection[idx])


def _in_any(points: np.ndarray, rings: tuple[np.ndarray, ...], boxes: np.ndarray) -> np.ndarray:
    """(K, ...) membership of points (..., 2) in each ring; rings whose bounding box (K, 2, 2) misses every point
    are skipped."""
    out = np.zeros((len(rings),) + points.shape[:-1], dtype=bool)
    if not rings:
        return out
    flat = points.reshape(-1, 2)
    lo, hi = flat.min(axis=0), flat.max(axis=0)
    overlapping = np.all(boxes[:, 1] > lo, axis=1) & np.all(boxes[:, 0] < hi, axis=1)
    for k in np.flatnonzero(overlapping):
        out[k] = points_in_ring(points, rings[k])
    return out


def ego_area_flags(coords: np.ndarray, rear_axle_xy: np.ndarray, layers: MapLayers) -> EgoAreaFlags:
    """``coords`` (P, T, 5, 2): corners FL, RL, RR, FR and centre; ``rear_axle_xy`` (P, T, 2)."""
    in_lane = _in_any(coords, layers.lane_rings, layers.lane_boxes)  # (L, P, T, 5): corners and centre at once
    corners_in_lane = in_lane[..., :4]
    lanes_touched = np.any(corners_in_lane, axis=-1).sum(axis=0)  # lanes holding at least one corner
    one_lane_holds_all = np.any(np.all(corners_in_lane, axis=-1), axis=0)
    multiple_lanes = (lanes_touched > 1) & ~one_lane_holds_all

    in_drivable = _in_any(coords[..., :4, :], layers.drivable_rings, layers.drivable_boxes)
    non_drivable = ~np.all(np.any(in_drivable, axis=0), axis=-1) if len(layers.drivable_rings) else np.ones(coords.shape[:2], bool)

    center_on_route = np.any(in_lane[layers.lane_on_route, ..., 4], axis=0)
    inter = _in_any(np.concatenate([coords[..., 4:5, :], rear_axle_xy[..., None, :]], axis=-2), layers.intersection_rings, layers.intersection_boxes)
    inter = np.any(inter, axis=0)  # (P, T, 2): centre, rear axle
    return EgoAreaFlags(
        multiple_lanes=multiple_lanes,
        non_drivable_area=non_drivable,
        oncoming_traffic=~center_on_route,
        center_in_intersection=inter[..., 0],
        rear_axle_in_intersection=inter[..., 1],
    )
