"""PDM-Closed, the privileged reference planner that supplies EP's normaliser (``shared/specs/epdms.md`` §5.2, §8.5).

15 proposals: the centreline shifted by -1, 0, +1 m, each driven by IDM at 0.2 ... 1.0 x the lane's speed limit
(15 m/s without one) against constant-velocity forecasts of the objects and red lights on the path; every proposal
is tracked with the NAVSIM tracker, scored with the same scorer (no history, so HC = 1; no EC), and the best
``pdm_score`` = product x (5 EP + 5 TTC + 2 LK + 2 HC) / 14 wins.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import interpolate_polyline, points_in_polygon, polyline_arclength, project_to_polyline
from evalkit.core.tracker import simulate_reference
from evalkit.core.types import StateIndex as S
from evalkit.core.traffic import TrafficFrames
from metrics.context import MapLayers, Observation, with_red_lights
from metrics.epdms import MULTIPLIERS, score_proposals
from metrics.progress import normalised_progress

LATERAL_OFFSETS_M = (-1.0, 0.0, 1.0)
SPEED_FRACTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
FALLBACK_SPEED_MPS = 15.0
IDM_MIN_GAP_M = 1.0
IDM_HEADWAY_S = 1.5
IDM_ACCEL_MAX = 1.5
IDM_DECEL_MAX = 3.0
IDM_EXPONENT = 10.0
PATH_STEP_M = 1.0
PATH_MARGIN_M = 20.0
"""Path kept behind the ego and beyond the furthest point it can reach in 4 s [m]."""


@dataclass(frozen=True)
class PDMClosedResult:
    states: np.ndarray
    """(41, 11) simulated states of the chosen proposal."""
    index: int
    scores: np.ndarray
    """(15,) pdm_score of every proposal."""
    proposals: np.ndarray
    """(15, 41, 3) IDM reference poses of every proposal (rear axle, world)."""


def constant_velocity_observation(obs: Observation) -> Observation:
    """Every object moves on from its t = 0 state at constant speed and heading (PDM-Closed's forecast)."""
    t = np.arange(obs.x.shape[1]) * C.SIM_DT_S
    alive = obs.valid[:, :1]
    x0, y0, h0, v0 = obs.x[:, :1], obs.y[:, :1], obs.heading[:, :1], obs.speed[:, :1]
    moved = dict(x=x0 + v0 * np.cos(h0) * t, y=y0 + v0 * np.sin(h0) * t, heading=np.repeat(h0, len(t), axis=1),
                 speed=np.repeat(v0, len(t), axis=1), valid=np.repeat(alive, len(t), axis=1))
    frames = TrafficFrames(**{**obs.track_fields(), **moved}, reactive=obs.reactive)
    return with_red_lights(frames, obs.red_light_rings, obs.red_light_active)


def _dense_path(centerline: np.ndarray, lateral_m: float, s_from: float, s_to: float) -> np.ndarray:
    """The centreline between arc lengths ``s_from`` and ``s_to`` [m] at 1 m steps, shifted ``lateral_m`` left."""
    s = np.arange(s_from, s_to + PATH_STEP_M, PATH_STEP_M)
    pts, heading = interpolate_polyline(centerline, s)
    return pts + lateral_m * np.column_stack([-np.sin(heading), np.cos(heading)])


def _path_view(path: np.ndarray, forecast: Observation):
    """Arc lengths and |lateral offsets| (T, N) of the forecast objects on ``path``, shared by all speed fractions."""
    n, num = len(forecast.ids), forecast.x.shape[1]
    if n == 0:
        return np.zeros((num, 0)), np.zeros((num, 0))
    s, d = project_to_polyline(np.column_stack([forecast.x.T.ravel(), forecast.y.T.ravel()]), path)
    return s.reshape(num, n), np.abs(d).reshape(num, n)


def _idm_rollout(path: np.ndarray, view, s0: float, v0: float, target: float, forecast: Observation) -> np.ndarray:
    """Rear-axle arc lengths (41,) along ``path`` driven by IDM against the forecast objects and red lights."""
    cum = polyline_arclength(path)
    num = C.NUM_SIM_STATES
    obj_s, obj_d = view
    stop_s = []
    for ring, active in zip(forecast.red_light_rings, forecast.red_light_active):
        inside = points_in_polygon(path, ring)
        first = int(np.argmax(inside)) if inside.any() else 0
        stop_s.append((cum[first] if first > 0 else np.inf, active))
    s, v = np.empty(num), v0
    s[0] = s0
    front = C.EGO_REAR_AXLE_TO_FRONT_M
    sqrt_ab = 2.0 * np.sqrt(IDM_ACCEL_MAX * IDM_DECEL_MAX)
    for k in range(num - 1):
        gap, v_lead = np.inf, 0.0
        if len(forecast.ids):
            corridor = forecast.width_m / 2.0 + C.EGO_HALF_WIDTH_M
            ahead = forecast.valid[:, k] & (obj_d[k] < corridor) & (obj_s[k] > s[k])
            if ahead.any():
                gaps = obj_s[k][ahead] - s[k] - front - forecast.length_m[ahead] / 2.0
                j = int(np.argmin(gaps))
                gap, v_lead = gaps[j], forecast.speed[ahead, k][j]
        for entry, active in stop_s:
            if active[k] and s[k] + front <= entry + 0.5 and entry - s[k] - front < gap:
                gap, v_lead = entry - s[k] - front, 0.0
        s_star = max(IDM_MIN_GAP_M + v * IDM_HEADWAY_S + v * (v - v_lead) / sqrt_ab, 0.0)
        interaction = (s_star / max(gap, 1e-3)) ** 2 if np.isfinite(gap) else 0.0
        a = IDM_ACCEL_MAX * (1.0 - (v / max(target, 0.1)) ** IDM_EXPONENT - interaction)
        a = float(np.clip(a, -IDM_DECEL_MAX, IDM_ACCEL_MAX))
        s[k + 1] = s[k] + max(v * C.SIM_DT_S + 0.5 * a * C.SIM_DT_S**2, 0.0)
        v = max(v + a * C.SIM_DT_S, 0.0)
    return s


def pdm_closed(initial_state: np.ndarray, layers: MapLayers, obs: Observation) -> PDMClosedResult:
    """Plan with PDM-Closed from ``initial_state`` (11,) in the scene described by ``layers`` and ``obs``."""
    forecast = constant_velocity_observation(obs)
    limit = layers.centerline_speed_limit_mps or FALLBACK_SPEED_MPS
    v0 = float(np.hypot(initial_state[S.VELOCITY_X], initial_state[S.VELOCITY_Y]))
    proposals = []
    s_ego = float(project_to_polyline(initial_state[None, [S.X, S.Y]], layers.centerline)[0][0])
    reach = max(limit, v0) * C.NUM_SIM_STEPS * C.SIM_DT_S + PATH_MARGIN_M
    for lateral in LATERAL_OFFSETS_M:
        path = _dense_path(layers.centerline, lateral, max(0.0, s_ego - PATH_MARGIN_M), s_ego + reach)
        s0 = float(project_to_polyline(initial_state[None, [S.X, S.Y]], path)[0][0])
        view = _path_view(path, forecast)
        for frac in SPEED_FRACTIONS:
            s = _idm_rollout(path, view, s0, v0, frac * limit, forecast)
            pts, heading = interpolate_polyline(path, s)
            poses = np.column_stack([pts, heading])
            proposals.append(poses)
    proposals = np.stack(proposals)
    states = simulate_reference(initial_state, proposals)
    scored = score_proposals(states, layers, forecast, history=None)
    pool = [(p.progress_m, p.multiplier_product) for p in scored]
    scores = np.array([
        p.multiplier_product
        * (5 * normalised_progress(p.progress_m, pool).value + 5 * p.metrics["ttc"].value + 2 * p.metrics["lk"].value + 2 * p.metrics["hc"].value)
        / 14.0
        for p in scored
    ])
    best = int(np.argmax(scores))
    return PDMClosedResult(states[best], best, scores, proposals)


__all__ = ["pdm_closed", "PDMClosedResult", "constant_velocity_observation", "MULTIPLIERS"]
