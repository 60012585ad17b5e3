import numpy as np
import pytest

from metrics.geometry_forecast import depth_errors, forecast_table, static_baseline


def test_perfect_and_known_errors():
    true = np.array([[10.0, 0.0, 0.0], [0.0, 5.0, 0.0], [3.0, 4.0, 0.0]])
    valid = np.ones(3, bool)
    assert depth_errors(true, true, valid) == (0.0, 1.0)
    pred = true * np.array([[1.1], [2.0], [1.0]])  # depths 11, 10, 5 against 10, 5, 5
    abs_rel, delta = depth_errors(pred, true, valid)
    assert abs_rel == pytest.approx((0.1 + 1.0 + 0.0) / 3)
    assert delta == pytest.approx(2 / 3)  # 1.1 and 1.0 pass, 2.0 fails
    assert np.isnan(depth_errors(pred, true, np.zeros(3, bool))[0])


def test_static_baseline_is_perfect_for_a_still_world_and_not_for_a_moving_one():
    rng = np.random.default_rng(0)
    current = rng.uniform(-20, 20, size=(1, 2, 4, 5, 3))
    still = static_baseline(current, 3)
    valid = np.ones(still.shape[:-1], bool)
    table = forecast_table(still, still, valid)
    assert table["abs_rel_mean"] == 0.0 and table["delta1_mean"] == 1.0
    moved = still.copy()
    moved[..., 0] -= np.arange(1, 4)[None, :, None, None, None] * 2.0  # the ego drove 2 m per step
    assert forecast_table(still, moved, valid)["abs_rel_mean"] > 0.0
