"""Geometry-forecasting metrics of the GeoWAM paper's Table 1 (``shared/specs/geowam.md`` §5, §7.7).

Per sample and future step k: ray depth d = ||p|| [m] of every valid pixel in the ego frame of t + k, predicted
depth clamped at 1e-3 m, no median scaling (metric); Abs Rel = mean |d_hat - d| / d and delta1 = share of pixels
with max(d_hat / d, d / d_hat) < 1.25, pooled over the views of the sample, then averaged over samples.
"""

from __future__ import annotations

import numpy as np

MIN_PRED_DEPTH_M = 1e-3
DELTA_THRESHOLD = 1.25


def depth_errors(pred_points: np.ndarray, true_points: np.ndarray, valid: np.ndarray) -> tuple[float, float]:
    """(Abs Rel, delta1) of one sample: points (..., 3) in metres, ``valid`` (...) the ground-truth mask."""
    d_true = np.linalg.norm(true_points[valid], axis=-1)
    if len(d_true) == 0:
        return float("nan"), float("nan")
    d_pred = np.maximum(np.linalg.norm(pred_points[valid], axis=-1), MIN_PRED_DEPTH_M)
    abs_rel = float(np.mean(np.abs(d_pred - d_true) / d_true))
    ratio = np.maximum(d_pred / d_true, d_true / d_pred)
    return abs_rel, float(np.mean(ratio < DELTA_THRESHOLD))


def forecast_table(pred: np.ndarray, true: np.ndarray, valid: np.ndarray) -> dict[str, np.ndarray]:
    """Per-step Abs Rel and delta1 (F,) and their means, from (N, F, V, H, W, 3) predictions and truths in metres."""
    n, f = pred.shape[:2]
    abs_rel = np.full((n, f), np.nan)
    delta = np.full((n, f), np.nan)
    for i in range(n):
        for k in range(f):
            abs_rel[i, k], delta[i, k] = depth_errors(pred[i, k], true[i, k], valid[i, k])
    per_step_abs, per_step_delta = np.nanmean(abs_rel, axis=0), np.nanmean(delta, axis=0)
    return {"abs_rel": per_step_abs, "delta1": per_step_delta,
            "abs_rel_mean": float(np.nanmean(per_step_abs)), "delta1_mean": float(np.nanmean(per_step_delta))}


def static_baseline(current: np.ndarray, steps: int) -> np.ndarray:
    """Reuse the current-frame points (N, V, H, W, 3) for every future step: (N, F, V, H, W, 3).

    (The paper's "ego-warp" baseline needs the warped points re-projected into the future cameras' pixel grid,
    with a z-buffer; it is not here yet.)"""
    return np.repeat(current[:, None], steps, axis=1)
