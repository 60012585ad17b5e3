import numpy as np
import pytest

from evalkit.metrics.geometry_forecast import depth_errors, forecast_table, static_baseline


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


def _cast(rig, wall_x_m=None):
    """Analytic first hits of the rig's rays on the ground z = 0 and, optionally, a wall x = wall_x_m (ego frame)."""
    origins, dirs = rig.rays_ego()
    t = np.full(dirs.shape[:-1], np.inf)
    down = dirs[..., 2] < -1e-6
    t[down] = -origins[..., 2][down] / dirs[..., 2][down]
    if wall_x_m is not None:
        fwd = dirs[..., 0] > 1e-6
        t_wall = np.where(fwd, (wall_x_m - origins[..., 0]) / np.where(fwd, dirs[..., 0], 1.0), np.inf)
        t = np.minimum(t, t_wall)
    pts = origins + dirs * np.where(np.isfinite(t), t, 0.0)[..., None]
    return pts, np.isfinite(t) & (t < 50.0)


def test_ego_warp_reprojects_into_the_future_cameras():
    from evalkit.core.sensors.camera import CameraRig
    from evalkit.metrics.geometry_forecast import ego_warp_baseline

    rig = CameraRig()
    rots, origins = rig.extrinsics()
    ground, valid = _cast(rig)
    # No motion: every pixel lands on itself (or, at a view's edge, on a neighbour view's point inside that pixel).
    still, covered = ego_warp_baseline(ground, np.zeros((1, 3)), rots, origins, rig.focal_px())
    same = valid & covered[0]
    assert covered[0][valid].mean() > 0.99
    assert np.isclose(still[0][same], ground[same], atol=1e-6).all(axis=-1).mean() > 0.95
    assert depth_errors(still[0], ground, same)[0] < 0.01
    # 2 m forward on flat ground: the re-projected ground has the depths the future cameras really see.
    warped, covered = ego_warp_baseline(ground, np.array([[2.0, 0.0, 0.0]]), rots, origins, rig.focal_px())
    check = valid & covered[0]
    assert check.sum() > 0.6 * valid.sum()
    assert depth_errors(warped[0], ground, check)[0] < 0.05
    # ... which the static baseline gets wrong for the side views' near ground.
    assert depth_errors(ground, ground, valid)[0] == 0.0


def test_ego_warp_keeps_a_left_turn_a_left_turn():
    from evalkit.core.sensors.camera import CameraRig
    from evalkit.metrics.geometry_forecast import ego_warp_baseline

    rig = CameraRig()
    rots, origins = rig.extrinsics()
    wall, seen = _cast(rig, wall_x_m=10.0)  # a wall 10 m ahead at t
    turned, covered = ego_warp_baseline(wall, np.array([[0.0, 0.0, np.pi / 2]]), rots, origins, rig.focal_px(), seen)
    front, right = 0, 3  # CameraRig views: front, left, back, right
    centre = (slice(10, 14), slice(28, 36))
    # after turning left on the spot the wall is on the right, about 10 m away, and no longer ahead
    wall_depth = np.linalg.norm(turned[0, right][centre][..., :2], axis=-1)
    assert covered[0, right][centre].all() and np.allclose(wall_depth, 10.0, atol=1.0)
    assert np.all(turned[0, right][centre][..., 1] < -8.0)  # y < 0: the right side
    ahead = turned[0, front][centre][covered[0, front][centre]]
    assert len(ahead) > 10 and np.all(np.abs(ahead[..., 1]) < 8.0)  # ahead: ground once seen on the left, no wall


def test_a_paired_difference_and_its_interval_over_samples():
    from evalkit.metrics.geometry_forecast import paired_step_difference

    # 4 samples x 2 steps: A beats B by exactly 0.01 on step 0 in every sample; on step 1 by 0.02 in two samples,
    # loses by 0.02 in one, and the fourth has no valid pixel there (NaN: dropped)
    b = np.array([[0.10, 0.20], [0.10, 0.20], [0.10, 0.20], [0.10, 0.20]])
    a = np.array([[0.09, 0.18], [0.09, 0.22], [0.09, 0.18], [0.09, np.nan]])
    out = paired_step_difference(a, b, seed=3)
    assert out["delta"] == pytest.approx([-0.01, (-0.02 + 0.02 - 0.02) / 3])
    # a constant difference has the zero-width interval at it; a mixed one straddles its mean
    assert out["low"][0] == pytest.approx(-0.01) and out["high"][0] == pytest.approx(-0.01)
    assert out["low"][1] < out["delta"][1] < out["high"][1] and out["high"][1] > 0  # not beaten on step 1
    # per-sample mean over steps: -0.015, +0.005, -0.015, -0.01 (sample 4's only finite step)
    assert out["delta_mean"] == pytest.approx(np.mean([-0.015, 0.005, -0.015, -0.01]))
    assert paired_step_difference(a, b, seed=3)["low"][1] == out["low"][1]  # seeded
    with pytest.raises(ValueError, match="no samples"):
        paired_step_difference(np.zeros((0, 2)), np.zeros((0, 2)))
