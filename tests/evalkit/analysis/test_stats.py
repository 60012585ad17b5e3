import math

import numpy as np
import pytest

from evalkit.analysis.stats import bootstrap_ci, paired_test, permutation_p, sign_test, welch_ci


def test_bootstrap_is_reproducible_by_seed_and_moves_with_it():
    values = np.random.default_rng(3).normal(0.0, 1.0, 50)
    assert bootstrap_ci(values, seed=7) == bootstrap_ci(values, seed=7)
    assert bootstrap_ci(values, seed=7) != bootstrap_ci(values, seed=8)


def test_bootstrap_interval_of_a_large_sample_is_the_normal_one():
    values = np.random.default_rng(0).normal(2.0, 1.0, 4000)
    low, high = bootstrap_ci(values, seed=0, n_resamples=4000)
    half = 1.96 * values.std(ddof=1) / np.sqrt(len(values))  # 0.031
    assert low == pytest.approx(values.mean() - half, abs=0.004)
    assert high == pytest.approx(values.mean() + half, abs=0.004)


def test_constant_and_empty_samples():
    assert bootstrap_ci(np.zeros(10), seed=0) == (0.0, 0.0)
    assert bootstrap_ci(np.full(4, 0.25), seed=0) == (0.25, 0.25)
    assert all(np.isnan(bootstrap_ci(np.array([np.nan]), seed=0)))


def test_sign_test_by_hand():
    assert sign_test(np.ones(10)) == pytest.approx(2 / 1024)  # 10 of 10 positive, two-sided
    assert sign_test(np.array([1.0, -1.0, 0.0, 0.0])) == 1.0  # ties dropped: 1 of 2
    assert sign_test(np.zeros(5)) == 1.0


def test_permutation_test_enumerates_small_samples_exactly():
    # 2^3 sign patterns of (1, 1, 1); |mean| >= 1 for all-plus and all-minus: p = 2/8
    assert permutation_p(np.ones(3), seed=0) == pytest.approx(0.25)
    assert permutation_p(np.zeros(6), seed=0) == 1.0


def test_paired_test_counts_and_rejects_mismatched_shapes():
    base = np.array([0.5, 0.5, 0.5, 0.5])
    new = np.array([0.6, 0.4, 0.5, np.nan])
    t = paired_test(base, new, seed=0)
    assert t.n == 3 and t.improved == 1 and t.worsened == 1
    assert t.mean_delta == pytest.approx(0.0)
    with pytest.raises(ValueError, match="pair up"):
        paired_test(np.zeros(3), np.zeros(4), seed=0)


# evalkit.analysis.stats avoids importing scipy.stats (1.3-1.9 s of `evalkit compare`'s start-up) by drawing its random
# numbers as scipy.stats 1.17 does. These check, on samples shaped like evaluation results (EPDMS in [0, 1] with
# many zeros and ties, paired deltas, a handful of groups), that it gives scipy's numbers.
def _samples():
    rng = np.random.default_rng(11)
    scores = np.where(rng.random(120) < 0.3, 0.0, rng.uniform(0.4, 1.0, 120))
    yield rng.normal(0.0, 1.0, 5)
    yield rng.normal(0.2, 1.0, 13)
    yield scores
    yield scores - np.where(rng.random(120) < 0.3, 0.0, rng.uniform(0.4, 1.0, 120))
    yield np.round(rng.exponential(1.0, 300), 1)  # heavy ties, skewed
    yield np.array([0.0] * 19 + [1.0])  # one unit differs: a very skewed bootstrap


def _scipy_bootstrap(values, seed, n_resamples, method):
    from scipy import stats

    res = stats.bootstrap(
        (values,), np.mean, n_resamples=n_resamples, method=method, rng=np.random.default_rng(seed), vectorized=True
    )
    return res.confidence_interval.low, res.confidence_interval.high


@pytest.mark.parametrize("seed", [0, 5])
def test_bootstrap_gives_scipys_bca_interval(seed):
    for values in _samples():
        ours = bootstrap_ci(values, seed=seed, n_resamples=2000)
        assert ours == pytest.approx(_scipy_bootstrap(values, seed, 2000, "BCa"), rel=1e-12, abs=1e-12)


def test_bootstrap_falls_back_to_the_percentile_interval_where_bca_is_undefined():
    import warnings

    # two units, one resample drawn (seed 0: both draws the 1): every bootstrap mean above the sample mean, z0 = inf
    values = np.array([0.0, 1.0])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        bca = _scipy_bootstrap(values, 0, 1, "BCa")
    assert not np.all(np.isfinite(bca))  # scipy's BCa is undefined here
    assert bootstrap_ci(values, seed=0, n_resamples=1) == pytest.approx(_scipy_bootstrap(values, 0, 1, "percentile"))


def test_sign_test_gives_scipys_binomial_test():
    from scipy import stats

    for values in _samples():
        nonzero = values[values != 0]
        expected = stats.binomtest(int((nonzero > 0).sum()), len(nonzero), 0.5).pvalue
        assert sign_test(values) == pytest.approx(expected, rel=1e-12)
    assert sign_test(np.array([1.0] * 600 + [-1.0] * 400)) == pytest.approx(
        stats.binomtest(600, 1000, 0.5).pvalue, rel=1e-9
    )
    assert sign_test(np.array([1.0] * 5 + [-1.0] * 5)) == 1.0


@pytest.mark.parametrize("n_resamples", [200, 10_000])
def test_permutation_test_gives_scipys_sign_flip_test(n_resamples):
    from scipy import stats

    for values in _samples():
        res = stats.permutation_test(
            (values, np.zeros_like(values)),
            lambda a, b, axis: np.mean(a - b, axis=axis),
            permutation_type="samples",
            n_resamples=n_resamples,
            vectorized=True,
            rng=np.random.default_rng(3),
        )
        assert permutation_p(values, seed=3, n_resamples=n_resamples) == pytest.approx(min(1.0, res.pvalue), rel=1e-12)


def test_welch_interval_by_hand():
    # new 1, 2, 3 (mean 2, variance 1) against a constant base: se = sqrt(1/3), df = 2, t(0.975, 2) = 4.3027
    low, high = welch_ci(np.array([1.0, 2.0, 3.0]), np.zeros(3))
    assert low == pytest.approx(2 - 4.302653 * math.sqrt(1 / 3), abs=1e-5)
    assert high == pytest.approx(2 + 4.302653 * math.sqrt(1 / 3), abs=1e-5)
    assert low < 0 < high  # three seeds spread this much do not resolve a 2-point gain
    # equal variances and sizes: df = 2 (n - 1) = 4, se = sqrt(2 / 3), t(0.975, 4) = 2.7764
    low, high = welch_ci(np.array([4.0, 5.0, 6.0]), np.array([1.0, 2.0, 3.0]))
    assert (low, high) == pytest.approx((3 - 2.776445 * math.sqrt(2 / 3), 3 + 2.776445 * math.sqrt(2 / 3)), abs=1e-5)
    assert low > 0
    assert welch_ci(np.array([1.0, 1.0]), np.array([0.0, 0.0])) == (1.0, 1.0)
    assert all(math.isnan(x) for x in welch_ci(np.array([1.0]), np.array([0.0, 1.0])))
