import numpy as np
import pytest

from metrics.geometry_forecast import depth_errors, ego_warp_baseline, forecast_table, static_baseline


def test_perfect_and_known_errors():
    true = np.array([[10.0, 0.0, 0.0], [0.0, 5.0, 0.0], [3.0, 4.0, 0.0]])
    valid = np.ones(3, bool)
    assert depth_errors(true, true, valid) == (0.0, 1.0)
    pred = true * np.array([[1.1], [2.0], [1.0]])  # depths 11, 10, 5 against 10, 5, 5
    abs_rel, delta = depth_errors(pred, true, valid)
    assert abs_rel == pytest.approx((0.1 + 1.0 + 0.0) / 3)
    assert delta == pytest.approx(2 / 3)  # 1.1 and 1.0 pass, 2.0 fails
    assert np.isnan(depth_errors(pred, true, np.zeros(3, bool))[0])


def test_ego_warp_is_exact_for_a_static_world_and_static_is_not():
    rng = np.random.default_rng(0)
    world = rng.uniform(-20, 20, size=(1, 2, 4, 5, 3))  # current-frame points (N, V, H, W, 3), ego at the origin
    poses = np.array([[[2.0, 0.5, 0.1], [4.0, 1.0, 0.2]]])
    warped = ego_warp_baseline(world, poses)
    # a point fixed in the world, seen from the moved ego, is exactly what the warp predicts
    x, y, yaw = poses[0, 1]
    c, s = np.cos(yaw), np.sin(yaw)
    p = world[0, 1, 2, 3]
    expected = [c * (p[0] - x) + s * (p[1] - y), -s * (p[0] - x) + c * (p[1] - y), p[2]]
    assert np.allclose(warped[0, 1, 1, 2, 3], expected)
    valid = np.ones(warped.shape[:-1], bool)
    table = forecast_table(warped, warped, valid)
    assert table["abs_rel_mean"] == 0.0 and table["delta1_mean"] == 1.0
    static = forecast_table(static_baseline(world, 2), warped, valid)
    assert static["abs_rel_mean"] > 0.0
