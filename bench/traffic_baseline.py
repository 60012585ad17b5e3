"""Reactive IDM as it was before its projections were windowed: every object projected onto every segment of every
vehicle's path at each of the 40 steps, one desired-speed and light-entry search per vehicle, the path thinned with
one ``np.linalg.norm`` per logged point. The peer of ``bench/traffic.py``; the two give identical frames."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import point_polyline_distance, points_in_polygon, polyline_arclength
from evalkit.core.traffic import (
    PARKED_SPEED_MPS,
    PATH_POINT_SPACING_M,
    STOP_LINE_MARGIN_M,
    TrafficFrames,
    TrafficInput,
    _extend,
    _lane_path,
    _pad_paths,
    _pose_on_paths,
    _replay,
    overlapping_ego_at_start,
)
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.core.types import StateIndex as S


def _vehicle_path(inp: TrafficInput, i: int) -> np.ndarray:
    pts = np.column_stack([inp.x[i], inp.y[i]])[inp.valid[i]]
    keep = [0]
    for k in range(1, len(pts)):
        if np.linalg.norm(pts[k] - pts[keep[-1]]) >= PATH_POINT_SPACING_M:
            keep.append(k)
    pts = pts[keep]
    t0 = inp.t0_index
    heading = float(inp.heading[i, t0])
    xy0 = np.array([inp.x[i, t0], inp.y[i, t0]])
    if len(pts) < 2 or polyline_arclength(pts)[-1] < 2.0:
        lane_path = _lane_path(inp.scene_map, xy0, heading)
        if lane_path is not None:
            return _extend(lane_path, heading)
        pts = np.vstack([xy0, xy0 + np.array([np.cos(heading), np.sin(heading)])])
    return _extend(pts, heading)


def _desired_speed(inp: TrafficInput, xy: np.ndarray) -> float:
    best, best_d = C.IDM_TARGET_VELOCITY_MPS, np.inf
    for lane in inp.scene_map.lanes:
        d = point_polyline_distance(xy[None], lane.centerline)[0]
        if d < best_d:
            best, best_d = lane.speed_limit_mps, d
    return float(best) if best_d < 5.0 else C.IDM_TARGET_VELOCITY_MPS


def _project_many(points: np.ndarray, paths: np.ndarray, cums: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length and distance (A, M) of points (M, 2) projected onto each of the paths (A, P, 2)."""
    a, ab = paths[:, :-1], np.diff(paths, axis=1)  # (A, P-1, 2)
    seg = np.linalg.norm(ab, axis=-1)
    rel = points[None, :, None, :] - a[:, None]  # (A, M, P-1, 2)
    t = np.clip(np.einsum("amps,aps->amp", rel, ab) / np.maximum(seg, 1e-12)[:, None] ** 2, 0.0, 1.0)
    t = np.where(seg[:, None] > 1e-9, t, 0.0)
    off = rel - t[..., None] * ab[:, None]
    dist_sq = off[..., 0] ** 2 + off[..., 1] ** 2
    best = np.argmin(dist_sq, axis=-1)  # (A, M)
    take = lambda arr: np.take_along_axis(arr, best[..., None], axis=-1)[..., 0]
    s_best = take(np.broadcast_to(cums[:, None, :-1], t.shape)) + take(t) * take(np.broadcast_to(seg[:, None], t.shape))
    return s_best, np.sqrt(take(dist_sq))


def reactive_idm(inp: TrafficInput, ego_states: np.ndarray) -> TrafficFrames:
    """IDM traffic reacting to the simulated ego ``ego_states`` (T, 11); returns T frames from t = 0.

    Objects overlapping the ego at t = 0 are dropped here too, as in log replay (NAVSIM's IDM path is not traced
    that far, ``docs/spec.md`` §1.5; dropping keeps both policies comparable).
    """
    num_states = len(ego_states)
    t0 = inp.t0_index
    kept = ~overlapping_ego_at_start(inp, ego_states[0])
    inp = inp.subset(kept)
    n = len(inp.ids)
    moving = np.array([np.any(inp.speed[i][inp.valid[i]] > PARKED_SPEED_MPS) for i in range(n)], dtype=bool)
    is_idm = np.array([t == AgentType.VEHICLE for t in inp.types], bool) & inp.valid[:, t0] & moving
    frames = _replay(inp, num_states, np.ones(n, bool))
    x, y, heading, speed, valid = frames.x, frames.y, frames.heading, frames.speed, frames.valid
    idm = np.where(is_idm)[0]
    if len(idm) == 0:
        return frames

    paths, cums = _pad_paths([_vehicle_path(inp, i) for i in idm])
    xy0 = np.column_stack([inp.x[idm, t0], inp.y[idm, t0]])
    s = np.diagonal(_project_many(xy0, paths, cums)[0]).copy()
    v = inp.speed[idm, t0].astype(np.float64).copy()
    v0 = np.maximum(np.array([_desired_speed(inp, p) for p in xy0]), 0.1)
    lengths, widths = inp.length_m[idm], inp.width_m[idm]

    # where each path enters each light's connector polygon (arc length [m], inf if never or if it starts inside)
    entry = np.full((len(idm), len(inp.light_polygons)), np.inf)
    for a in range(len(idm)):
        dense_s = np.arange(0.0, min(cums[a, -1], s[a] + 150.0), 0.5)
        dense, _ = _pose_on_paths(
            np.repeat(paths[a : a + 1], len(dense_s), 0), np.repeat(cums[a : a + 1], len(dense_s), 0), dense_s
        )
        for j, ring in enumerate(inp.light_polygons):
            inside = points_in_polygon(dense, ring)
            first = int(np.argmax(inside)) if inside.any() else 0
            if first > 0:
                entry[a, j] = dense_s[first]

    sqrt_ab = 2.0 * np.sqrt(C.IDM_ACCEL_MAX_MPS2 * C.IDM_DECEL_MAX_MPS2)
    valid[idm, :] = True
    self_mask = np.zeros((len(idm), n + 1), bool)
    self_mask[np.arange(len(idm)), idm] = True
    for k in range(num_states):
        pos, hdg = _pose_on_paths(paths, cums, s)
        x[idm, k], y[idm, k], heading[idm, k], speed[idm, k] = pos[:, 0], pos[:, 1], hdg, v
        if k == num_states - 1:
            break
        ego = ego_states[k]
        ego_c = ego[[S.X, S.Y]] + C.EGO_REAR_AXLE_TO_CENTER_M * np.array(
            [np.cos(ego[S.HEADING]), np.sin(ego[S.HEADING])]
        )
        # candidates: every object (index n is the ego); invalid ones are masked out
        obj_xy = np.vstack([np.column_stack([x[:, k], y[:, k]]), ego_c[None]])
        obj_len = np.append(inp.length_m, C.EGO_LENGTH_M)
        obj_w = np.append(inp.width_m, C.EGO_WIDTH_M)
        obj_v = np.append(speed[:, k], np.hypot(ego[S.VELOCITY_X], ego[S.VELOCITY_Y]))
        obj_h = np.append(heading[:, k], ego[S.HEADING])
        obj_ok = np.append(valid[:, k], True)
        s_obj, lat = _project_many(obj_xy, paths, cums)
        near = np.hypot(obj_xy[None, :, 0] - pos[:, None, 0], obj_xy[None, :, 1] - pos[:, None, 1]) < C.IDM_RADIUS_M
        ahead = (
            obj_ok[None]
            & ~self_mask
            & near
            & (s_obj > s[:, None])
            & (lat < (widths[:, None] + obj_w[None]) / 2.0 + 0.2)
        )
        gaps = np.where(ahead, s_obj - s[:, None] - (lengths[:, None] + obj_len[None]) / 2.0, np.inf)
        lead = np.argmin(gaps, axis=1)
        rows = np.arange(len(idm))
        gap = gaps[rows, lead]
        v_lead = np.where(np.isfinite(gap), obj_v[lead] * np.cos(obj_h[lead] - hdg), 0.0)
        if len(inp.light_polygons):
            red = (inp.light_states[:, k] == TrafficLightState.RED)[None]
            front = (s + lengths / 2.0)[:, None]
            stop_gap = np.where(red & (front <= entry + 0.5), entry - front - STOP_LINE_MARGIN_M, np.inf).min(axis=1)
            use_stop = stop_gap < gap
            gap = np.where(use_stop, stop_gap, gap)
            v_lead = np.where(use_stop, 0.0, v_lead)
        free = 1.0 - (v / v0) ** C.IDM_EXPONENT
        s_star = np.maximum(C.IDM_MIN_GAP_M + v * C.IDM_HEADWAY_S + v * (v - v_lead) / sqrt_ab, 0.0)
        interaction = np.where(np.isfinite(gap), (s_star / np.maximum(gap, 1e-3)) ** 2, 0.0)
        accel = np.clip(C.IDM_ACCEL_MAX_MPS2 * (free - interaction), -C.IDM_DECEL_MAX_MPS2, C.IDM_ACCEL_MAX_MPS2)
        s = s + np.maximum(v * C.SIM_DT_S + 0.5 * accel * C.SIM_DT_S**2, 0.0)
        v = np.maximum(v + accel * C.SIM_DT_S, 0.0)
    reactive = np.zeros(n, bool)
    reactive[idm] = True
    return replace(frames, x=x, y=y, heading=heading, speed=speed, valid=valid, reactive=reactive)
