import numpy as np
import pytest

from evalkit.metrics.two_stage import followup_weights, group_score


def test_kernel_example_from_the_spec():
    # distances 0.3 m and 0.8 m with sigma^2 = 0.1 normalise to (0.940, 0.060)
    w = followup_weights(np.zeros(2), np.array([[0.3, 0.0], [0.0, 0.8]]))
    assert w == pytest.approx([0.940, 0.060], abs=5e-4)
    assert w.sum() == pytest.approx(1.0)


def test_uniform_fallback_beyond_about_two_metres():
    near = followup_weights(np.zeros(2), np.array([[1.8, 0.0], [2.5, 0.0]]))
    assert near[0] > 0.99  # 1.8 m: still a sharp kernel
    far = followup_weights(np.zeros(2), np.array([[2.1, 0.0], [2.5, 0.0], [3.0, 0.0]]))
    assert far == pytest.approx([1 / 3] * 3)  # the raw sum is below 1e-8: uniform weights


def test_group_score_is_a_product_of_stages_averaged_over_sides():
    s = group_score(0.8, 0.6, np.array([1.0, 0.5]), np.array([0.75, 0.25]), np.array([0.0, 1.0]), np.array([0.5, 0.5]))
    assert s == pytest.approx(0.5 * (0.8 * 0.875 + 0.6 * 0.5))
