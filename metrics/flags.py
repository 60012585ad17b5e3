"""Per-step ego-area flags shared by several metrics (``shared/specs/epdms.md`` §2.0), over proposals and steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from metrics.context import MapLayers
from metrics.geometry import points_in_ring


@dataclass(frozen=True)
class EgoAreaFlags:
    """(P, T) booleans."""

    multiple_lanes: np.ndarray
    non_drivable_area: np.ndarray
    oncoming_traffic: np.ndarray
    center_in_intersection: np.ndarray
    rear_axle_in_intersection: np.ndarray


def _in_any(points: np.ndarray, rings: tuple[np.ndarray, ...]) -> np.ndarray:
    """(K, ...) membership of points (..., 2) in each ring."""
    if not rings:
        return np.zeros((0,) + points.shape[:-1], dtype=bool)
    return np.stack([points_in_ring(points, ring) for ring in rings])


def ego_area_flags(coords: np.ndarray, rear_axle_xy: np.ndarray, layers: MapLayers) -> EgoAreaFlags:
    """``coords`` (P, T, 5, 2): corners FL, RL, RR, FR and centre; ``rear_axle_xy`` (P, T, 2)."""
    corners, center = coords[..., :4, :], coords[..., 4, :]
    in_lane = _in_any(corners, layers.lane_rings)  # (L, P, T, 4)
    lanes_touched = np.any(in_lane, axis=-1).sum(axis=0)  # lanes holding at least one corner
    one_lane_holds_all = np.any(np.all(in_lane, axis=-1), axis=0)
    multiple_lanes = (lanes_touched > 1) & ~one_lane_holds_all

    in_drivable = _in_any(corners, layers.drivable_rings)
    non_drivable = ~np.all(np.any(in_drivable, axis=0), axis=-1) if len(layers.drivable_rings) else np.ones(corners.shape[:2], bool)

    route_rings = tuple(r for r, on in zip(layers.lane_rings, layers.lane_on_route) if on)
    center_on_route = np.any(_in_any(center, route_rings), axis=0) if route_rings else np.zeros(center.shape[:-1], bool)
    inter = layers.intersection_rings
    return EgoAreaFlags(
        multiple_lanes=multiple_lanes,
        non_drivable_area=non_drivable,
        oncoming_traffic=~center_on_route,
        center_in_intersection=np.any(_in_any(center, inter), axis=0) if inter else np.zeros(center.shape[:-1], bool),
        rear_axle_in_intersection=np.any(_in_any(rear_axle_xy, inter), axis=0) if inter else np.zeros(center.shape[:-1], bool),
    )
