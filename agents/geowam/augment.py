"""Moving objects added to training scenes that have too few near the ego: the forecast's hard case is what moves,
and a quarter of navtrain's clips show almost none of it (under 0.5 % object pixels).

A scene with fewer than ``wanted`` moving objects (speed above 1 m/s at t = 0) within ``radius_m`` of the ego gets
vehicles driving at a constant speed along lanes of its map, over the scene's whole time axis (-1.5 .. +4 s, world
frame). An added vehicle never comes near the ego's logged path (history and expert future) or another object at
any sample, so the expert's trajectory, the planning target, stays a sensible answer to the scene it now shows.
Deterministic: the draws are seeded by the scene's token.
"""

from __future__ import annotations

import dataclasses
import zlib

import numpy as np

from evalkit.core.frames import relative_to_absolute_poses
from evalkit.core.scene import AGENT_T0_INDEX, AgentTracks, Scene, agent_times_s
from evalkit.core.types import AgentType

MOVING_MIN_SPEED_MPS = 1.0
LENGTH_M, WIDTH_M = 4.6, 1.9
GAP_M = (2.0, 0.6)
"""Least gap [m] (longitudinal, lateral) between an added vehicle's box and the ego's, in the ego frame, at any
sample where the two head the same way (within 20 degrees): a neighbour lane's traffic passes, a car ahead keeps
its distance."""
CROSSING_CLEARANCE_M = 8.0
"""Least distance [m] between centres when the headings differ more (crossing traffic), and to other objects."""
PARALLEL_RAD = float(np.deg2rad(20.0))
EGO_CENTER_AHEAD_M = 1.5
"""The ego box's centre ahead of its rear axle [m] (the path is the rear axle's)."""
SPEED_RANGE_MPS = (2.0, 14.0)
ATTEMPTS = 30


def moving_near(scene: Scene, radius_m: float) -> int:
    """Objects moving faster than 1 m/s at t = 0 within ``radius_m`` of the ego."""
    ag, ego = scene.agents, scene.ego.current_pose
    if ag.num_agents == 0:
        return 0
    k = AGENT_T0_INDEX
    near = np.hypot(ag.x[:, k] - ego[0], ag.y[:, k] - ego[1]) < radius_m
    return int(np.sum(near & ag.valid[:, k] & (np.abs(ag.speed[:, k]) > MOVING_MIN_SPEED_MPS)))


def ego_path(scene: Scene) -> np.ndarray:
    """The ego's rear-axle poses (56, 3) (x, y [m], heading [rad]; world) on the agents' time axis: the logged
    history, then the expert future interpolated linearly between its 2 Hz poses (t = 0 first)."""
    ego = scene.ego
    future = relative_to_absolute_poses(ego.current_pose, ego.future_poses)
    knots_t = np.concatenate([[0.0], 0.5 * np.arange(1, len(future) + 1)])
    knots = np.vstack([ego.current_pose[None], future])
    knots[:, 2] = np.unwrap(knots[:, 2])
    t = agent_times_s()
    past = t < 0
    out = np.empty((len(t), 3))
    hist = ego.history_pose
    out[past] = hist[np.clip(len(hist) - 1 + np.round(t[past] / 0.1).astype(int), 0, len(hist) - 1)]
    out[~past] = np.column_stack([np.interp(t[~past], knots_t, knots[:, i]) for i in range(3)])
    return out


def clear_of_ego(pts: np.ndarray, heading: np.ndarray, ego: np.ndarray) -> bool:
    """Whether a vehicle at ``pts`` (T, 2), ``heading`` (T,) [world] keeps clear of the ego poses ``ego`` (T, 3)."""
    c, s = np.cos(ego[:, 2]), np.sin(ego[:, 2])
    dx, dy = pts[:, 0] - ego[:, 0], pts[:, 1] - ego[:, 1]
    lon, lat = c * dx + s * dy - EGO_CENTER_AHEAD_M, -s * dx + c * dy
    parallel = np.abs(np.angle(np.exp(1j * (heading - ego[:, 2])))) < PARALLEL_RAD
    boxes_apart = (np.abs(lon) >= LENGTH_M + GAP_M[0]) | (np.abs(lat) >= WIDTH_M + GAP_M[1])
    far = np.hypot(dx, dy) >= CROSSING_CLEARANCE_M
    return bool(np.all(np.where(parallel, boxes_apart, far)))


def _along(centerline: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (T, 2) and headings (T,) at arc lengths ``s`` [m] of a polyline, and whether each lies on it."""
    seg = np.diff(centerline, axis=0)
    length = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(length)])
    on = (s >= 0.0) & (s <= cum[-1])
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(seg) - 1)
    frac = np.clip((s - cum[i]) / np.maximum(length[i], 1e-9), 0.0, 1.0)
    pts = centerline[i] + seg[i] * frac[:, None]
    return pts, np.arctan2(seg[i, 1], seg[i, 0]), on


def with_moving_objects(scene: Scene, wanted: int = 4, radius_m: float = 25.0) -> Scene:
    """``scene`` with vehicles added until ``wanted`` move within ``radius_m`` of the ego at t = 0 (as many as
    fit the clearance rules; the scene itself when it has enough already or its map has no lane to use)."""
    missing = wanted - moving_near(scene, radius_m)
    lanes = [lane for lane in scene.map.lanes if len(lane.centerline) >= 2]
    if missing <= 0 or not lanes or scene.ego.future_poses is None:
        return scene
    rng = np.random.default_rng(zlib.crc32(f"moving-objects:{scene.token}".encode()))
    t = agent_times_s()
    ego, ego_now = ego_path(scene), scene.ego.current_pose[:2]
    ag = scene.agents
    others = [np.where(ag.valid[i][:, None], np.column_stack([ag.x[i], ag.y[i]]), np.nan) for i in range(ag.num_agents)]
    added: list[dict] = []
    for _ in range(ATTEMPTS):
        if len(added) == missing:
            break
        lane = lanes[rng.integers(len(lanes))]
        line = np.asarray(lane.centerline, float)
        d = np.hypot(line[:, 0] - ego_now[0], line[:, 1] - ego_now[1])
        if d.min() > radius_m:
            continue
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(line, axis=0).T))])
        speed = rng.uniform(*SPEED_RANGE_MPS)
        s_now = cum[np.argmin(d)] + rng.uniform(-radius_m, radius_m)
        pts, heading, on = _along(line, s_now + speed * t)
        if not on[AGENT_T0_INDEX] or np.hypot(*(pts[AGENT_T0_INDEX] - ego_now)) > radius_m:
            continue
        if not clear_of_ego(pts[on], heading[on], ego[on]):
            continue
        if any(np.nanmin(np.hypot(*(pts[on] - o[on]).T), initial=np.inf) < CROSSING_CLEARANCE_M for o in others):
            continue
        track = np.where(on[:, None], pts, np.nan)
        others.append(track)
        added.append(
            {
                "x": np.where(on, pts[:, 0], 0.0),
                "y": np.where(on, pts[:, 1], 0.0),
                "heading": np.where(on, heading, 0.0),
                "speed": np.where(on, speed, 0.0),
                "valid": on,
            }
        )
    if not added:
        return scene
    n = len(added)
    stack = {
        f: np.vstack([getattr(ag, f)] + [a[f][None] for a in added]) for f in ("x", "y", "heading", "speed", "valid")
    }
    agents = AgentTracks(
        ids=tuple(ag.ids) + tuple(f"moving-{i}" for i in range(n)),
        types=tuple(ag.types) + (AgentType.VEHICLE,) * n,
        length_m=np.concatenate([ag.length_m, np.full(n, LENGTH_M)]),
        width_m=np.concatenate([ag.width_m, np.full(n, WIDTH_M)]),
        **stack,
    )
    return dataclasses.replace(scene, agents=agents)
