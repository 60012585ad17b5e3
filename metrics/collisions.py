"""NC (no at-fault collisions, §2.1) and TTC (time to collision within bound, §2.6)."""

from __future__ import annotations

import numpy as np

from evalkit.core import constants as C
from evalkit.core.frames import normalize_angle
from evalkit.core.geometry import oriented_boxes_overlap
from evalkit.core.scene import PACIFICA, EgoFootprint
from evalkit.core.types import StateIndex as S
from evalkit.metrics.context import Observation
from evalkit.metrics.flags import EgoAreaFlags
from evalkit.metrics.result import MetricResult
from evalkit.metrics.shapes import box_corners, segments_intersect_boxes

STOPPED_SPEED_NC_MPS = 0.05
"""nuPlan's 'stopped' threshold for the ego and for tracks in the collision classification."""
STOPPED_SPEED_TTC_MPS = 5e-3
BEHIND_ANGLE_RAD = np.deg2rad(150.0)
AHEAD_ANGLE_RAD = np.deg2rad(30.0)
TTC_OFFSETS = tuple(range(0, int(1.0 / C.SIM_DT_S), 3))  # (0, 3, 6, 9) steps = 0, 0.3, 0.6, 0.9 s


def _contacts(ego_center, ego_heading, obj_x, obj_y, obj_h, obs, footprint: EgoFootprint):
    """Boolean contacts over broadcast (..., N) ego/object pairs: bounding circles first, then the separating-axis
    test on the few pairs that are close. ``ego_center`` (..., 1, 2) and ``ego_heading`` (..., 1) of the ego box
    ``footprint``; ``obj_*`` broadcast to (..., N), objects on the last axis."""
    d = np.hypot(ego_center[..., 0] - obj_x, ego_center[..., 1] - obj_y)
    radius = np.hypot(obs.length_m, obs.width_m) / 2.0
    ego_radius = float(np.hypot(footprint.half_length_m, footprint.half_width_m))
    near = d <= ego_radius + radius + 1e-9
    hits = np.zeros(near.shape, dtype=bool)
    if near.any():
        idx = np.nonzero(near)
        n = idx[-1]
        pick = lambda a: np.broadcast_to(a, near.shape)[idx]
        centers = np.broadcast_to(ego_center, near.shape + (2,))[idx]
        hits[idx] = oriented_boxes_overlap(
            centers,
            pick(ego_heading),
            footprint.length_m,
            footprint.width_m,
            np.column_stack([pick(obj_x), pick(obj_y)]),
            pick(obj_h),
            obs.length_m[n],
            obs.width_m[n],
        )
    return hits


def _angle_to(states_t: np.ndarray, target_xy: np.ndarray) -> float:
    """|angle| [rad] between the ego heading and the vector from its rear axle to ``target_xy``."""
    d = target_xy - states_t[[S.X, S.Y]]
    return float(abs(normalize_angle(np.arctan2(d[1], d[0]) - states_t[S.HEADING])))


def no_at_fault_collisions(
    states: np.ndarray, coords: np.ndarray, flags: EgoAreaFlags, obs: Observation, footprint: EgoFootprint = PACIFICA
) -> list[MetricResult]:
    """NC per proposal: 0 for an at-fault contact with a vehicle, pedestrian or bicycle, 0.5 with a static object."""
    num_p = states.shape[0]
    if len(obs.ids) == 0:
        return [MetricResult("nc", 1.0) for _ in range(num_p)]
    hits = _contacts(
        coords[:, :, None, 4, :],
        states[:, :, None, S.HEADING],
        obs.x.T[None],
        obs.y.T[None],
        obs.heading.T[None],
        obs,
        footprint,
    )
    hits &= obs.valid.T[None]  # (P, T, N)
    if not hits.any():
        return [MetricResult("nc", 1.0) for _ in range(num_p)]
    is_agent = obs.is_agent
    stopped_track = ~is_agent | (obs.first_seen_speed() <= STOPPED_SPEED_NC_MPS)
    ego_speed = np.hypot(states[..., S.VELOCITY_X], states[..., S.VELOCITY_Y])
    out = []
    for p in range(num_p):
        ignore: set[int] = set()  # objects once in a contact that was not the ego's fault: later ones are ignored
        counted: set[int] = set()  # objects already scored: a later contact with one cannot lower the value
        value, step, who, kind = 1.0, None, None, ""
        for t, n in np.argwhere(hits[p]):
            if n in ignore or n in counted:
                continue
            if ego_speed[p, t] <= STOPPED_SPEED_NC_MPS:
                collision, at_fault = "stopped_ego", False
            elif stopped_track[n]:
                collision, at_fault = "stopped_track", True
            elif _angle_to(states[p, t], np.array([obs.x[n, t], obs.y[n, t]])) > BEHIND_ANGLE_RAD:
                collision, at_fault = "active_rear", False
            elif segments_intersect_boxes(
                coords[p, t, 0],
                coords[p, t, 3],
                box_corners(obs.x[n, t], obs.y[n, t], obs.heading[n, t], obs.length_m[n], obs.width_m[n]),
            ):
                collision, at_fault = "active_front", True
            else:
                collision = "active_lateral"
                at_fault = bool(flags.multiple_lanes[p, t] or flags.non_drivable_area[p, t])
            if not at_fault:
                ignore.add(int(n))
                continue
            score = 0.0 if is_agent[n] else 0.5
            counted.add(int(n))
            if score < value:
                value, step, who, kind = score, int(t), obs.ids[n], collision
            if value == 0.0:
                break  # nothing scores lower
        out.append(MetricResult("nc", value, True, step, who, kind))
    return out


def time_to_collision(
    states: np.ndarray,
    coords: np.ndarray,
    flags: EgoAreaFlags,
    obs: Observation,
    offsets_steps: tuple[int, ...] = TTC_OFFSETS,
    footprint: EgoFootprint = PACIFICA,
) -> list[MetricResult]:
    """TTC per proposal: 0 if the ego box, projected 0 / 0.3 / 0.6 / 0.9 s ahead (``offsets_steps``) at constant
    velocity from any step 0 ... 31 (the last that keeps the farthest projection inside the 4 s), overlaps an object
    that is ahead (or not behind while the ego straddles lanes, is off-road or has its rear axle in an
    intersection)."""
    num_p = states.shape[0]
    if len(obs.ids) == 0:
        return [MetricResult("ttc", 1.0) for _ in range(num_p)]
    last_step = C.NUM_SIM_STEPS - offsets_steps[-1]
    steps = np.arange(last_step + 1)
    speed = np.hypot(states[:, steps, S.VELOCITY_X], states[:, steps, S.VELOCITY_Y])  # (P, 32)
    heading = states[:, steps, S.HEADING]
    direction = np.stack([np.cos(heading), np.sin(heading)], -1)  # (P, 32, 2)
    offsets = np.array(offsets_steps)
    shift = (
        speed[..., None, None] * direction[:, :, None, :] * (offsets[None, None, :, None] * C.SIM_DT_S)
    )  # (P, 32, K, 2)
    future = steps[:, None] + offsets[None, :]  # (32, K)
    center = coords[:, : last_step + 1, 4, :][:, :, None, :] + shift  # (P, 32, K, 2) projected box centres

    fx, fy, fh = (a[:, future].transpose(1, 2, 0)[None] for a in (obs.x, obs.y, obs.heading))  # (1, 32, K, N)
    hits = _contacts(center[..., None, :], heading[:, :, None, None], fx, fy, fh, obs, footprint)
    hits &= obs.valid[:, future].transpose(1, 2, 0)[None]
    risky = flags.multiple_lanes | flags.non_drivable_area | flags.rear_axle_in_intersection
    out = []
    for p in range(num_p):
        ignore: set[int] = set()
        result = MetricResult("ttc", 1.0)
        for t, k, n in np.argwhere(hits[p]):
            if n in ignore or speed[p, t] < STOPPED_SPEED_TTC_MPS:
                continue
            tk = int(future[t, k])
            angle = _angle_to(states[p, t], np.array([obs.x[n, tk], obs.y[n, tk]]))
            if angle < AHEAD_ANGLE_RAD or (risky[p, t] and angle <= BEHIND_ANGLE_RAD):
                result = MetricResult(
                    "ttc", 0.0, True, int(t), obs.ids[n], f"projected {offsets[k] * C.SIM_DT_S:.1f} s ahead"
                )
                break
            ignore.add(int(n))
        out.append(result)
    return out
