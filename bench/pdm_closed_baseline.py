"""PDM-Closed's planning as it was before its rollouts were batched: one IDM loop per proposal (15 per scene), every
forecast object projected onto every segment of the offset's path, and the tracker of ``bench/tracker_baseline.py``.
The scorer is today's (the same call in both). The peer of ``bench/pdm_closed.py``; the two give identical plans."""

from __future__ import annotations

import numpy as np
import tracker_baseline

from evalkit.core import constants as C
from evalkit.core.geometry import interpolate_polyline, points_in_polygon, polyline_arclength, project_to_polyline
from evalkit.core.types import StateIndex as S
from evalkit.metrics.epdms import score_proposals
from evalkit.metrics.pdm_closed import (
    FALLBACK_SPEED_MPS,
    IDM_ACCEL_MAX,
    IDM_DECEL_MAX,
    IDM_EXPONENT,
    IDM_HEADWAY_S,
    IDM_MIN_GAP_M,
    LATERAL_OFFSETS_M,
    PATH_MARGIN_M,
    SPEED_FRACTIONS,
    PDMClosedResult,
    _dense_path,
    constant_velocity_observation,
)
from evalkit.metrics.progress import normalised_progress


def _path_view(path, forecast):
    n, num = len(forecast.ids), forecast.x.shape[1]
    if n == 0:
        return np.zeros((num, 0)), np.zeros((num, 0))
    s, d = project_to_polyline(np.column_stack([forecast.x.T.ravel(), forecast.y.T.ravel()]), path)
    return s.reshape(num, n), np.abs(d).reshape(num, n)


def _idm_rollout(path, view, s0, v0, target, forecast):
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


def pdm_closed(initial_state, layers, obs) -> PDMClosedResult:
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
            proposals.append(np.column_stack([pts, heading]))
    proposals = np.stack(proposals)
    states = tracker_baseline.simulate_reference(initial_state, proposals)
    scored = score_proposals(states, layers, forecast, history=None)
    pool = [(p.progress_m, p.multiplier_product) for p in scored]
    scores = np.array(
        [
            p.multiplier_product
            * (
                5 * normalised_progress(p.progress_m, pool).value
                + 5 * p.metrics["ttc"].value
                + 2 * p.metrics["lk"].value
                + 2 * p.metrics["hc"].value
            )
            / 14.0
            for p in scored
        ]
    )
    best = int(np.argmax(scores))
    return PDMClosedResult(states[best], best, scores, proposals)
