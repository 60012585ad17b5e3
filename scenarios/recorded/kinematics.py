"""How a recorded track becomes the ego's rear-axle states: the documented rules of the conversion, each tested on a
signal whose answer is known (``tests/scenarios/recorded/test_kinematics.py``).

* **Rear axle.** A pose given at the box centre is moved back along its heading by
  :data:`~evalkit.core.constants.EGO_REAR_AXLE_TO_CENTER_M` (1.461 m, the scored ego's centre-to-rear-axle
  distance), so the box evalkit scores for the ego stands where the recorded box stood.
* **Velocity and acceleration.** Where the source logs the ego's velocity (Argoverse 2), the velocity is the
  log's and the acceleration its Savitzky-Golay derivative; elsewhere both are the Savitzky-Golay first and second
  derivatives of the rear-axle x and y. The filter spans :data:`WINDOW` samples (0.9 s at 10 Hz, a cubic), and
  the vectors are rotated into the body frame of each sample (longitudinal, lateral). Plain finite differences put
  the recording's position noise into jerk spikes that fail history comfort (HC) on a smooth drive, and an
  Argoverse 2 track's first positions lag its logged speed by up to 2.5 m/s.
* **Resampling** to 10 Hz is linear in time for x and y and along the shortest arc for the heading.

World frame throughout: metres, seconds, radians.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M, SIM_DT_S

WINDOW = 9
"""Samples in the derivative's window (0.9 s at 10 Hz)."""
POLYORDER = 3


def centre_to_rear_axle(pose_xyh: np.ndarray, offset_m: float = EGO_REAR_AXLE_TO_CENTER_M) -> np.ndarray:
    """(T, 3) box-centre poses (x [m], y [m], heading [rad]; world) moved back to the rear axle."""
    pose = np.asarray(pose_xyh, dtype=np.float64)
    out = pose.copy()
    out[:, 0] -= offset_m * np.cos(pose[:, 2])
    out[:, 1] -= offset_m * np.sin(pose[:, 2])
    return out


def body_frame_derivatives(
    pose_xyh: np.ndarray, world_velocity: np.ndarray | None = None, dt_s: float = SIM_DT_S
) -> tuple[np.ndarray, np.ndarray]:
    """(velocity (T, 2) [m/s], acceleration (T, 2) [m/s^2]) in each sample's body frame (longitudinal, lateral), from
    (T, 3) world poses sampled every ``dt_s`` and, where the source logs it, the (T, 2) world velocity: see the
    module's rule (:data:`WINDOW`, a cubic; a shorter track uses all its samples, at least 3)."""
    pose = np.asarray(pose_xyh, dtype=np.float64)
    n = len(pose)
    if n < 3:
        raise ValueError(f"a track of {n} samples has no derivative; expected at least 3")
    window = min(WINDOW, n if n % 2 else n - 1)
    order = min(POLYORDER, window - 1)
    sg = lambda y, deriv: savgol_filter(y, window, order, deriv=deriv, delta=dt_s, mode="interp")
    if world_velocity is None:
        world_v = np.stack([sg(pose[:, k], 1) for k in (0, 1)], 1)
        world_a = np.stack([sg(pose[:, k], 2) for k in (0, 1)], 1)
    else:
        world_v = np.asarray(world_velocity, dtype=np.float64).reshape(n, 2)
        world_a = np.stack([sg(world_v[:, k], 1) for k in (0, 1)], 1)
    cos, sin = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    to_body = lambda v: np.column_stack([cos * v[:, 0] + sin * v[:, 1], -sin * v[:, 0] + cos * v[:, 1]])
    return to_body(world_v), to_body(world_a)


def resample(times_s: np.ndarray, pose_xyh: np.ndarray, new_times_s: np.ndarray) -> np.ndarray:
    """(T', 3) poses at ``new_times_s`` from (T, 3) poses at increasing ``times_s``: x and y linear in time, the
    heading along the shortest arc; outside the recorded span the ends are held."""
    times = np.asarray(times_s, dtype=np.float64)
    pose = np.asarray(pose_xyh, dtype=np.float64)
    if np.any(np.diff(times) <= 0):
        raise ValueError("times_s: expected strictly increasing sample times")
    heading = np.unwrap(pose[:, 2])
    out = np.column_stack(
        [
            np.interp(new_times_s, times, pose[:, 0]),
            np.interp(new_times_s, times, pose[:, 1]),
            np.interp(new_times_s, times, heading),
        ]
    )
    out[:, 2] = (out[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return out
