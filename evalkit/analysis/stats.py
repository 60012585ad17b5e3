"""Paired statistics over evaluation units (scenes, or groups for two-stage runs): seeded bootstrap intervals, the
sign test and the sign-flip permutation test. Pure functions of numpy arrays.

The unit must be what the headline score averages: NAVSIM's two-stage EPDMS is the mean of group scores S_g, so a
two-stage comparison resamples groups, never scenes (a group's stage-2 scenes are not independent of its stage 1).

Written on numpy and the standard library rather than ``scipy.stats`` because importing ``scipy.stats`` takes 1.3-1.9 s,
which was most of ``evalkit compare``'s start-up. Each function draws its random numbers exactly as ``scipy.stats``
1.17 does (the same generator calls in the same order), so a seed gives the intervals and p-values scipy gives:
``tests/evalkit/analysis/test_stats.py`` checks them against scipy to 1e-12.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

DEFAULT_RESAMPLES = 10_000
CONFIDENCE = 0.95
_NORMAL = NormalDist()
# A null statistic within this relative distance of the observed one counts as equal to it (scipy's rule): a
# permuted mean can differ from the identical observed mean by rounding alone.
_TIE_RELATIVE = 100 * float(np.finfo(np.float64).eps)
# binomtest's tolerance for "as probable as the observed count" (scipy's rule)
_BINOM_RELATIVE = 1 + 1e-7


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


def _ndtri(p: float) -> float:
    """Standard normal quantile; NaN outside (0, 1) and +-inf at the ends, as scipy.special.ndtri."""
    if p == 0.0:
        return -math.inf
    if p == 1.0:
        return math.inf
    if not 0.0 < p < 1.0:
        return math.nan
    return _NORMAL.inv_cdf(p)


def _bca_levels(values: np.ndarray, boot_means: np.ndarray, alpha: float) -> tuple[float, float]:
    """The bias-corrected and accelerated quantile levels (Efron & Tibshirani 14.3, 15.4 eq. 15.36) of the mean."""
    n = len(values)
    theta = values.mean()
    z0 = _ndtri(
        float((np.count_nonzero(boot_means < theta) + np.count_nonzero(boot_means <= theta)) / (2 * len(boot_means)))
    )
    leave_one_out = np.broadcast_to(np.arange(n), (n, n))[~np.eye(n, dtype=bool)].reshape(n, n - 1)
    jack = values[leave_one_out].mean(axis=-1)
    u = (n - 1) * (jack.mean() - jack)
    accel = 1 / 6 * (np.sum(u**3) / n**3) / (np.sum(u**2) / n**2) ** 1.5
    levels = []
    for z in (_ndtri(alpha), -_ndtri(alpha)):
        num = z0 + z
        level = z0 + num / (1 - accel * num)
        levels.append(
            _NORMAL.cdf(level) if math.isfinite(level) else (math.nan if math.isnan(level) else float(level > 0))
        )
    return levels[0], levels[1]


def bootstrap_ci(
    values: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """BCa bootstrap interval of the mean of ``values`` (NaN dropped); the same seed gives the same interval. A
    constant sample has the zero-width interval at its value (BCa is undefined there); an empty one is NaN; where
    BCa's levels are undefined (a degenerate jackknife) the percentile interval of the same resamples."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)]
    if len(values) == 0:
        return math.nan, math.nan
    if np.ptp(values) == 0.0:
        return float(values[0]), float(values[0])
    alpha = (1 - confidence) / 2
    with np.errstate(divide="ignore", invalid="ignore"):
        boot_means = values[np.random.default_rng(seed).integers(0, len(values), (n_resamples, len(values)))].mean(
            axis=-1
        )
        low, high = _bca_levels(values, boot_means, alpha)
    if not (0.0 <= low <= 1.0 and 0.0 <= high <= 1.0):
        # scipy redraws with the same seed for its percentile fallback: the same resamples
        low, high = alpha, 1 - alpha
    q = np.quantile(boot_means, [low, high])
    return float(q[0]), float(q[1])


def sign_test(deltas: np.ndarray) -> float:
    """Two-sided exact sign test p-value of the median difference being zero (ties dropped; 1.0 with no non-ties):
    the probability, under Binomial(n, 1/2), of every count no more probable than the observed one."""
    deltas = np.asarray(deltas, dtype=np.float64)
    deltas = deltas[np.isfinite(deltas) & (deltas != 0.0)]
    n = len(deltas)
    if n == 0:
        return 1.0
    k = int((deltas > 0).sum())
    weights = [math.comb(n, j) for j in range(n + 1)]  # exact integers: no underflow for any n
    observed = weights[k]
    extreme = sum(w for w in weights if w * _BINOM_RELATIVE <= observed or w == observed)
    return min(1.0, extreme / 2**n)


def permutation_p(deltas: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES) -> float:
    """Two-sided sign-flip permutation p-value of the mean paired difference: exact (every one of the 2^n sign
    patterns) when 2^n <= ``n_resamples``, else ``n_resamples`` random patterns with the +1 correction."""
    deltas = np.asarray(deltas, dtype=np.float64)
    deltas = deltas[np.isfinite(deltas)]
    n = len(deltas)
    if n == 0 or not np.any(deltas):
        return 1.0
    exact = n_resamples >= 2**n
    if exact:
        flipped = np.array(list(itertools.product((False, True), repeat=n)), dtype=bool).reshape(-1, n)
    else:
        # one random order of (unit's value, 0) per unit and resample, drawn as scipy's paired permutations are
        pairs = np.random.default_rng(seed).permuted(np.tile(np.arange(2), (n_resamples, n, 1)), axis=-1)
        flipped = pairs[..., 0] == 1
    null = np.where(flipped, 0.0 - deltas, deltas - 0.0).mean(axis=-1)
    observed = (deltas - 0.0).mean()
    gamma = abs(_TIE_RELATIVE * observed)
    extra = 0 if exact else 1
    less = (np.count_nonzero(null <= observed + gamma) + extra) / (len(null) + extra)
    greater = (np.count_nonzero(null >= observed - gamma) + extra) / (len(null) + extra)
    return float(min(1.0, 2 * min(less, greater)))


def paired_test(base: np.ndarray, new: np.ndarray, seed: int, n_resamples: int = DEFAULT_RESAMPLES) -> PairedTest:
    """NEW - BASE per unit: mean, bootstrap interval, sign and permutation tests, counts of better / worse units."""
    base, new = np.asarray(base, dtype=np.float64), np.asarray(new, dtype=np.float64)
    if base.shape != new.shape:
        raise ValueError(
            f"paired_test: base and new must pair up unit by unit, got shapes {base.shape} and {new.shape}"
        )
    deltas = new - base
    deltas = deltas[np.isfinite(deltas)]
    low, high = bootstrap_ci(deltas, seed, n_resamples)
    return PairedTest(
        n=len(deltas),
        mean_delta=float(deltas.mean()) if len(deltas) else math.nan,
        ci_low=low,
        ci_high=high,
        sign_p=sign_test(deltas),
        permutation_p=permutation_p(deltas, seed, n_resamples),
        improved=int((deltas > 0).sum()),
        worsened=int((deltas < 0).sum()),
    )


def welch_ci(new: np.ndarray, base: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Welch's t interval of mean(new) - mean(base) for two small independent samples (a variant's seeds against the
    reference's: retrained checkpoints are not paired across variants), with the Welch-Satterthwaite degrees of
    freedom. NaN when either sample has fewer than 2 values; a zero-width interval when neither varies."""
    new, base = (np.asarray(x, dtype=np.float64) for x in (new, base))
    new, base = new[np.isfinite(new)], base[np.isfinite(base)]
    if len(new) < 2 or len(base) < 2:
        return math.nan, math.nan
    delta = float(new.mean() - base.mean())
    va, vb = new.var(ddof=1) / len(new), base.var(ddof=1) / len(base)
    if va + vb == 0.0:
        return delta, delta
    df = (va + vb) ** 2 / (va**2 / (len(new) - 1) + vb**2 / (len(base) - 1))
    from scipy.special import stdtrit  # lazily: only sweep outputs need it (see the module docstring)

    half = float(stdtrit(df, 1 - (1 - confidence) / 2)) * math.sqrt(va + vb)
    return delta - half, delta + half
