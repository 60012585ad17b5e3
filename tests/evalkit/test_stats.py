import numpy as np
import pytest

from evalkit.stats import bootstrap_ci, paired_test, permutation_p, sign_test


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
