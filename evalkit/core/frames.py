"""Coordinate frames and the one conversion from highway-env's world.

evalkit's **world frame** is right-handed and z-up: x east, y north, heading counter-clockwise from +x, in radians.
The **ego frame** is attached to the ego's rear axle: x forward, y left.

highway-env draws its world straight onto pygame pixels, so its frame is **y-down**: its picture of a road is right,
but read as a right-handed frame it is mirrored (a right turn would become a left turn). Everything that leaves
highway-env goes through :func:`hwy_to_world_*` exactly once, in ``evalkit.core.highway``; everything that goes in
goes through :func:`world_to_hwy_*`.
"""

from __future__ import annotations

import numpy as np

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M


def normalize_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap radians to (-pi, pi] (NAVSIM's ``normalize_angle``: atan2 of sin and cos)."""
    return np.arctan2(np.sin(angle), np.cos(angle))


def principal_value(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap radians to [-pi, pi) (nuPlan's ``principal_value``, used by the bicycle model)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


# --- the highway-env boundary ----------------------------------------------------------------------
def hwy_to_world_xy(xy_hwy: np.ndarray) -> np.ndarray:
    """Positions [m] from highway-env's y-down frame, shape (..., 2), to the evalkit world frame."""
    out = np.array(xy_hwy, dtype=np.float64, copy=True)
    out[..., 1] *= -1.0
    return out


def hwy_to_world_heading(heading_hwy: np.ndarray | float) -> np.ndarray | float:
    """Heading [rad] from highway-env (clockwise on the y-down screen) to the world frame, wrapped to (-pi, pi]."""
    return normalize_angle(-np.asarray(heading_hwy, dtype=np.float64))


world_to_hwy_xy = hwy_to_world_xy  # the mirror is its own inverse


# --- rigid transforms -------------------------------------------------------------------------------
def relative_to_absolute_poses(origin: np.ndarray, poses_local: np.ndarray) -> np.ndarray:
    """Map poses (..., 3) = (x, y, heading) given in the frame of ``origin`` (x, y, heading; world) to the world."""
    origin = np.asarray(origin, dtype=np.float64)
    poses_local = np.asarray(poses_local, dtype=np.float64)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    out = np.empty_like(poses_local)
    out[..., 0] = origin[0] + c * poses_local[..., 0] - s * poses_local[..., 1]
    out[..., 1] = origin[1] + s * poses_local[..., 0] + c * poses_local[..., 1]
    out[..., 2] = normalize_angle(origin[2] + poses_local[..., 2])
    return out


def absolute_to_relative_poses(origin: np.ndarray, poses_world: np.ndarray) -> np.ndarray:
    """Inverse of :func:`relative_to_absolute_poses`: world poses (..., 3) into the frame of ``origin``."""
    origin = np.asarray(origin, dtype=np.float64)
    poses_world = np.asarray(poses_world, dtype=np.float64)
    c, s = np.cos(origin[2]), np.sin(origin[2])
    dx = poses_world[..., 0] - origin[0]
    dy = poses_world[..., 1] - origin[1]
    out = np.empty_like(poses_world)
    out[..., 0] = c * dx + s * dy
    out[..., 1] = -s * dx + c * dy
    out[..., 2] = normalize_angle(poses_world[..., 2] - origin[2])
    return out


def rotate_to_body(vec_world: np.ndarray, heading: np.ndarray | float) -> np.ndarray:
    """Express world-frame vectors (..., 2) in a body frame of the given heading [rad] (x forward, y left)."""
    vec_world = np.asarray(vec_world, dtype=np.float64)
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * vec_world[..., 0] + s * vec_world[..., 1], -s * vec_world[..., 0] + c * vec_world[..., 1]], -1)


def rear_axle_to_center(poses: np.ndarray, offset_m: float = EGO_REAR_AXLE_TO_CENTER_M) -> np.ndarray:
    """Shift rear-axle poses (..., 3) forward along their heading to the box centre."""
    poses = np.asarray(poses, dtype=np.float64)
    out = poses.copy()
    out[..., 0] += offset_m * np.cos(poses[..., 2])
    out[..., 1] += offset_m * np.sin(poses[..., 2])
    return out


def center_to_rear_axle(poses: np.ndarray, offset_m: float = EGO_REAR_AXLE_TO_CENTER_M) -> np.ndarray:
    """Inverse of :func:`rear_axle_to_center`."""
    return rear_axle_to_center(poses, -offset_m)
