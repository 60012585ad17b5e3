"""Per-step ego-area flags shared by several metrics (``docs/spec.md`` §2.0), over proposals and steps."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.metrics.context import MapLayers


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
        return EgoAreaFlags(
            self.multiple_lanes[idx],
            self.non_drivable_area[idx],
            self.oncoming_traffic[idx],
            self.center_in_intersection[idx],
            self.rear_axle_in_intersection[idx],
        )


def ego_area_flags(coords: np.ndarray, rear_axle_xy: np.ndarray, layers: MapLayers) -> EgoAreaFlags:
    """``coords`` (P, T, 5, 2): corners FL, RL, RR, FR and centre; ``rear_axle_xy`` (P, T, 2)."""
    in_lane = layers.lane_set.contains(coords)  # (L, P, T, 5): corners and centre at once
    corners_in_lane = in_lane[..., :4]
    lanes_touched = np.any(corners_in_lane, axis=-1).sum(axis=0)  # lanes holding at least one corner
    one_lane_holds_all = np.any(np.all(corners_in_lane, axis=-1), axis=0)
    multiple_lanes = (lanes_touched > 1) & ~one_lane_holds_all

    in_drivable = layers.drivable_set.contains(coords[..., :4, :])
    non_drivable = (
        ~np.all(np.any(in_drivable, axis=0), axis=-1) if len(layers.drivable_rings) else np.ones(coords.shape[:2], bool)
    )

    center_on_route = np.any(in_lane[layers.lane_on_route, ..., 4], axis=0)
    inter = layers.intersection_set.contains(np.concatenate([coords[..., 4:5, :], rear_axle_xy[..., None, :]], axis=-2))
    inter = np.any(inter, axis=0)  # (P, T, 2): centre, rear axle
    return EgoAreaFlags(
        multiple_lanes=multiple_lanes,
        non_drivable_area=non_drivable,
        oncoming_traffic=~center_on_route,
        center_in_intersection=inter[..., 0],
        rear_axle_in_intersection=inter[..., 1],
    )
