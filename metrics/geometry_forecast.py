"""Geometry-forecasting metrics in the manner of the GeoWAM paper's Table 1 (``docs/geowam.md``; not its numbers).

Per sample and future step k: ray depth d = ||p|| [m] of every valid pixel in the ego frame of t + k, predicted
depth clamped at 1e-3 m, no median scaling (metric); Abs Rel = mean |d_hat - d| / d and delta1 = share of pixels
with max(d_hat / d, d / d_hat) < 1.25, pooled over the views of the sample, then averaged over samples.
"""

from __future__ import annotations

import warnings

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


def step_errors(pred: np.ndarray, true: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(Abs Rel (F,), delta1 (F,)) of one sample from (F, V, H, W, 3) points in metres and its (F, V, H, W) mask."""
    pairs = [depth_errors(pred[k], true[k], valid[k]) for k in range(len(pred))]
    return np.array([a for a, _ in pairs]), np.array([d for _, d in pairs])


def summarize(abs_rel: np.ndarray, delta1: np.ndarray) -> dict:
    """Per-step means over samples of (N, F) per-sample errors (NaN samples skipped) and the mean over steps."""
    per_step_abs, per_step_delta = np.nanmean(abs_rel, axis=0), np.nanmean(delta1, axis=0)
    return {
        "abs_rel": per_step_abs,
        "delta1": per_step_delta,
        "abs_rel_mean": float(np.nanmean(per_step_abs)),
        "delta1_mean": float(np.nanmean(per_step_delta)),
    }


def paired_step_difference(
    a: np.ndarray, b: np.ndarray, seed: int = 0, resamples: int = 2000, confidence: float = 0.95
) -> dict:
    """Forecast A against forecast B on the same samples: per step the mean of the per-sample difference A - B of
    (N, F) errors (samples where either is NaN dropped, per step) and its percentile bootstrap interval over samples
    (the same ``seed``, the same interval), plus the same for the mean over steps. An interval wholly below 0 on
    Abs Rel (above 0 on delta1) says A beats B at that step beyond the sampling of clips."""
    d = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    n = len(d)
    if n == 0:
        raise ValueError("paired_step_difference: no samples")
    alpha = (1.0 - confidence) / 2.0
    idx = np.random.default_rng(seed).integers(0, n, (resamples, n))
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a step no sample has: NaN, as summarize gives
        boot = np.nanmean(d[idx], axis=1)  # (R, F)
        mean_over_steps = np.nanmean(d, axis=1)  # (N,)
        boot_mean = np.nanmean(mean_over_steps[idx], axis=1)
        return {
            "delta": np.nanmean(d, axis=0),
            "low": np.nanquantile(boot, alpha, axis=0),
            "high": np.nanquantile(boot, 1.0 - alpha, axis=0),
            "delta_mean": float(np.nanmean(mean_over_steps)),
            "low_mean": float(np.nanquantile(boot_mean, alpha)),
            "high_mean": float(np.nanquantile(boot_mean, 1.0 - alpha)),
        }


def forecast_table(pred: np.ndarray, true: np.ndarray, valid: np.ndarray) -> dict[str, np.ndarray]:
    """Per-step Abs Rel and delta1 (F,) and their means, from (N, F, V, H, W, 3) predictions and truths in metres."""
    rows = [step_errors(pred[i], true[i], valid[i]) for i in range(len(pred))]
    return summarize(np.array([a for a, _ in rows]), np.array([d for _, d in rows]))


def static_baseline(current: np.ndarray, steps: int) -> np.ndarray:
    """Reuse the current-frame points (N, V, H, W, 3) for every future step: (N, F, V, H, W, 3)."""
    return np.repeat(current[:, None], steps, axis=1)


def ego_warp_baseline(
    current: np.ndarray,
    future_poses: np.ndarray,
    cam_rotations: np.ndarray,
    cam_origins: np.ndarray,
    focal_px: float,
    source_valid: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The world held still, the ego moved by its true future motion: the current points re-projected into the
    future cameras.

    ``current`` (V, H, W, 3) points [m] in the ego frame at t (one sample); ``future_poses`` (F, 3) the true ego
    poses (x [m], y [m], heading [rad]) at t + k in the ego frame at t; ``cam_rotations`` (V, 3, 3) camera-to-ego
    rotations and ``cam_origins`` (V, 3) [m] (camera frame: x optical axis, y image-left, z image-up); ``focal_px``
    the pinhole focal length in pixels; ``source_valid`` (V, H, W) the current points to move (default all). Every
    current point of every view is moved into the ego frame at t + k and
    splatted into each view with a z-buffer (nearest camera depth wins). Returns the points (F, V, H, W, 3) in the
    ego frame at t + k and ``covered`` (F, V, H, W): pixels no point reached keep the static prediction (the
    current point of that pixel, as :func:`static_baseline`)."""
    v, h, w, _ = current.shape
    pts = current.reshape(-1, 3) if source_valid is None else current[source_valid]
    out = np.repeat(current[None], len(future_poses), axis=0).astype(np.float64)
    covered = np.zeros(out.shape[:-1], bool)
    for k, (x, y, yaw) in enumerate(future_poses):
        c, s = np.cos(yaw), np.sin(yaw)
        shifted = pts - np.array([x, y, 0.0])
        moved = np.stack(
            [c * shifted[:, 0] + s * shifted[:, 1], -s * shifted[:, 0] + c * shifted[:, 1], shifted[:, 2]], -1
        )
        for view in range(v):
            cam = (moved - cam_origins[view]) @ cam_rotations[view]  # R^T (p - o), row vectors
            ahead = cam[:, 0] > 1e-3
            col = np.floor(-cam[ahead, 1] / cam[ahead, 0] * focal_px + w / 2).astype(int)
            row = np.floor(-cam[ahead, 2] / cam[ahead, 0] * focal_px + h / 2).astype(int)
            inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
            depth, src = cam[ahead, 0][inside], moved[ahead][inside]
            pixel = row[inside] * w + col[inside]
            order = np.lexsort((depth, pixel))  # by pixel, nearest first
            first = np.ones(len(order), bool)
            first[1:] = pixel[order][1:] != pixel[order][:-1]
            winners = order[first]
            flat = out[k, view].reshape(-1, 3)
            flat[pixel[winners]] = src[winners]
            covered[k, view].reshape(-1)[pixel[winners]] = True
    return out, covered
