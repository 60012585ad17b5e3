"""GeoWAM's training clips: K = 3 history frames and F = 8 future frames at 2 Hz (rendered by
:mod:`evalkit.agents.geowam.clips` with the core's cameras).

For a scene at t = 0: frames at -1.0, -0.5, 0 s (the logged ego poses) and +0.5 ... +4.0 s (the logged expert
future), each rendered with the multiview rig from that frame's own ego pose, with the objects where the log has
them then. Targets: point maps in each frame's own ego frame, the expert future in the ego frame at t, and the
history relative poses; metric targets are scaled by 0.1 (DVGT's ``gt_scale_factor``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SCALE = 0.1
CLIPS_VERSION = 2
"""Bump when :class:`Clip` changes: the cache file is named after it (:func:`clips_cache_name`)."""


def clips_cache_name(moving_objects: bool = False) -> str:
    """The NPZ a split's clips are cached in beside its scenes: ``geowam-clips-v2.npz``, or, for training clips
    with moving objects added (:mod:`evalkit.agents.geowam.augment`), ``geowam-clips-v2-moving-m1.npz``."""
    return f"geowam-clips-v{CLIPS_VERSION}" + (f"-moving-m{MOVING_OBJECTS_VERSION}" if moving_objects else "") + ".npz"


MOVING_OBJECTS_VERSION = 1
"""Bump when :mod:`evalkit.agents.geowam.augment` changes what it adds."""
HISTORY_STEPS = (-10, -5, 0)  # 10 Hz samples of the 2 Hz history frames
FUTURE_STEPS = tuple(5 * (k + 1) for k in range(8))
OBJECT_MIN_HEIGHT_M = 0.3
"""Pixels whose true point is higher than this above the ground are "object" pixels (vehicles, pedestrians, static
objects, light heads): on the flat textured ground a static forecast is nearly exact, so the object pixels show where
forecasting has work to do (the geometry table's object rows, the training's object weight)."""


@dataclass(frozen=True)
class Clip:
    images: np.ndarray  # (K + F, V, H, W, 3) uint8
    points: np.ndarray  # (K + F, V, H, W, 3) float16, x0.1, each frame's own ego frame
    valid: np.ndarray  # (K + F, V, H, W) bool
    trajectory: np.ndarray  # (F, 3) float32: x, y [x0.1 m], yaw [rad] in the ego frame at t
    relative_pose: np.ndarray  # (K - 1, 3) float32: ego_{j-1} -> ego_j, x0.1 for x, y
    ego_status: np.ndarray  # (8,) float32: see ego_status_vector


def ego_status_vector(velocity: np.ndarray, acceleration: np.ndarray, command_one_hot: np.ndarray) -> np.ndarray:
    """GeoWAM's ego-status input (8,): velocity and acceleration at t in the ego body frame (longitudinal, lateral)
    [m/s, m/s^2] scaled by 0.1, then the one-hot driving command (left, straight, right, unknown)."""
    return np.concatenate(
        [
            np.asarray(velocity, float) * SCALE,
            np.asarray(acceleration, float) * SCALE,
            np.asarray(command_one_hot, float),
        ]
    ).astype(np.float32)
