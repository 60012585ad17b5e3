"""Paired statistics over evaluation units (scenes, or groups for two-stage runs): seeded bootstrap intervals, the
sign test and the sign-flip permutation test. Pure functions of numpy arrays; scipy does the resampling.

The unit must be what the headline score averages: NAVSIM's two-stage EPDMS is the mean of group scores S_g, so a
two-stage comparison resamples groups, never scenes (a group's stage-2 scenes are not independent of its stage 1).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

DEFAULT_RESAMPLES = 10_000
CONFIDENCE = 0.95


@dataclass(frozen=True)
class PairedTest:
    """The paired difference NEW - BASE over ``n`` units (NaN pairs dropped)."""

    n: int
    mean_delta: float
    ci_low: float
    ci_high: float
    sign_p: float
    permutation_p: float
    improved: int
    worsened: int


def bootstrap_ci(values: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES,
                 confidence: float = CONFIDENCE) -> tuple[float, float]:
    """BCa bootstrap interval of the mean of ``values`` (NaN dropped); the same seed gives the same interval. A
    constant sample has the zero-width interval at its value (BCa is undefined there); an empty one is NaN."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return math.nan, math.nan
    if np.ptp(values) == 0.0:
        return float(values[0]), float(values[0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # BCa's degenerate-jackknife warning: handled by the percentile fallback
        res = stats.bootstrap((values,), np.mean, n_resamples=n_resamples, confidence_level=confidence,
                              method="BCa", rng=np.random.default_rng(seed), vectorized=True)
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if not (math.isfinite(low) and math.isfinite(high)):
            res = stats.bootstrap((values,), np.mean, n_resamples=n_resamples, confidence_level=confidence,
                                  method="percentile", rng=np.random.default_rng(seed), vectorized=True)
            low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
    return low, high


def sign_test(deltas: np.ndarray) -> float:
    """Two-sided exact sign test p-value of the median difference being zero (ties dropped; 1.0 with no non-ties)."""
    deltas = np.asarray(deltas, dtype=np.float64)
    deltas = deltas[np.isfinite(deltas) & (deltas != 0.0)]
    if len(deltas) == 0:
        return 1.0
    return float(stats.binomtest(int((deltas > 0).sum()), len(deltas), 0.5).pvalue)


def permutation_p(deltas: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES) -> float:
    """Two-sided sign-flip permutation p-value of the mean paired difference (exact for up to ~13 units)."""
    deltas = np.asarray(deltas, dtype=np.float64)
    deltas = deltas[np.isfinite(deltas)]
    if len(deltas) == 0 or not np.any(deltas):
        return 1.0
    res = stats.permutation_test((deltas, np.zeros_like(deltas)), lambda a, b, axis: np.mean(a - b, axis=axis),
                                 permutation_type="samples", n_resamples=n_resamples, vectorized=True,
                                 rng=np.random.default_rng(seed))
    return float(min(1.0, res.pvalue))


def paired_test(base: np.ndarray, new: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES) -> PairedTest:
    """NEW - BASE per unit: mean, bootstrap interval, sign and permutation tests, counts of better / worse units."""
    base, new = np.asarray(base, dtype=np.float64), np.asarray(new, dtype=np.float64)
    if base.shape != new.shape:
        raise ValueError(f"paired_test: base and new must pair up unit by unit, got shapes {base.shape} and {new.shape}")
    deltas = new - base
    deltas = deltas[np.isfinite(deltas)]
    low, high = bootstrap_ci(deltas, seed, n_resamples)
    return PairedTest(n=len(deltas), mean_delta=float(deltas.mean()) if len(deltas) else math.nan, ci_low=low,
                      ci_high=high, sign_p=sign_test(deltas), permutation_p=permutation_p(deltas, seed, n_resamples),
                      improved=int((deltas > 0).sum()), worsened=int((deltas < 0).sum()))
