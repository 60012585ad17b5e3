"""Two-stage aggregation (``docs/spec.md`` §4.4-4.5): stage-2 kernel weights and the group score."""

from __future__ import annotations

import numpy as np

KERNEL_SIGMA_SQUARED_M2 = 0.1
UNIFORM_FALLBACK_ATOL = 1e-8


def followup_weights(
    planned_endpoint_xy: np.ndarray, start_points_xy: np.ndarray, sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2
) -> np.ndarray:
    """Gaussian weights (K,) of the stage-2 follow-ups from the distance [m] between the stage-1 planned endpoint
    (rear axle, world) and each follow-up's start point, normalised to sum 1. When the unnormalised sum is NaN or
    ``np.isclose(sum, 0)`` (about 2 m from every start point) all weights are 1/K: a discontinuity NAVSIM has."""
    d2 = np.sum((np.asarray(start_points_xy, float) - np.asarray(planned_endpoint_xy, float)) ** 2, axis=-1)
    raw = np.exp(-d2 / (2.0 * sigma_squared_m2))
    total = raw.sum()
    if np.isnan(total) or np.isclose(total, 0.0, atol=UNIFORM_FALLBACK_ATOL):
        return np.full(len(raw), 1.0 / len(raw))
    return raw / total


def group_score(
    orig: float,
    prev: float,
    now_scores: np.ndarray,
    now_weights: np.ndarray,
    prev_scores: np.ndarray,
    prev_weights: np.ndarray,
) -> float:
    """S_g = 1/2 [E(o) sum_i w_i E(a_i) + E(p) sum_i w'_i E(b_i)]: stage 1 times weighted stage 2, sides averaged."""
    return 0.5 * (orig * float(np.dot(now_weights, now_scores)) + prev * float(np.dot(prev_weights, prev_scores)))
