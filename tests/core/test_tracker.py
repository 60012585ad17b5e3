import numpy as np
import pytest

from evalkit.core import constants as C
from evalkit.core.frames import normalize_angle
from evalkit.core.tracker import (
    _SCALAR_MAX_BATCH,
    CURVATURE_FIT_MAX_CONDITION,
    _bicycle_step,
    _Columns,
    _fit_curvature,
    _fit_curvature_pinv,
    _lqr_commands,
    _Schedule,
    fit_velocity_and_curvature_profiles,
    initial_ego_state,
    interpolate_plan,
    simulate_plan,
    simulate_reference,
)
from evalkit.core.types import StateIndex as S
from evalkit.core.types import Trajectory


def straight_plan(speed, heading=0.0):
    return Trajectory(np.array([[speed * 0.5 * (k + 1), 0.0, 0.0] for k in range(8)]))


def test_straight_constant_speed_is_tracked_within_centimetres():
    for speed in (3.0, 10.0, 25.0):
        for heading in (0.0, 1.0, -2.5):
            state0 = initial_ego_state([5.0, -3.0, heading], [speed, 0.0], [0.0, 0.0])
            sim = simulate_plan(state0, straight_plan(speed))
            ref = interpolate_plan(state0[:3], straight_plan(speed).poses, 0.5)
            err = np.hypot(sim[:, S.X] - ref[:, 0], sim[:, S.Y] - ref[:, 1])
            assert sim.shape == (41, 11)
            assert err.max() < 0.02, (speed, heading, err.max())
            assert np.allclose(sim[:, S.VELOCITY_X], speed, atol=0.02)


def test_stop_plan_comes_to_rest_after_a_first_order_lag():
    state0 = initial_ego_state([0.0, 0.0, 0.0], [5.0, 0.0], [0.0, 0.0])
    sim = simulate_plan(state0, Trajectory(np.zeros((8, 3))))
    assert sim[-1, S.VELOCITY_X] < 0.2
    assert np.all(np.diff(sim[:, S.X]) >= -1e-9)  # never reverses
    # spec §10.13: stopping distance is about 1.1 * v (tau ~ 1.1 s)
    assert 4.5 < sim[-1, S.X] < 6.5


def _one(value: float) -> np.ndarray:
    return np.array([value])


def test_longitudinal_gain_is_ten_elevenths_and_stopping_controller_is_half():
    reference = np.zeros((1, 41, 3))
    velocity = np.full((1, 40), 7.0)
    curvature = np.zeros((1, 40))
    zero = _one(0.0)
    accel, steer = _lqr_commands(
        _Columns, zero, zero, zero, _one(5.0), zero, _Schedule(reference, velocity, curvature), 0
    )
    assert accel[0] == pytest.approx(10.0 / 11.0 * 2.0)
    assert steer[0] == pytest.approx(0.0)
    velocity[:] = 0.1
    accel, steer = _lqr_commands(
        _Columns, zero, zero, zero, _one(0.15), zero, _Schedule(reference, velocity, curvature), 0
    )
    assert accel[0] == pytest.approx(-0.5 * (0.15 - 0.1)) and steer[0] == 0.0


def _bicycle(v=0.0, steer=0.0, accel_cmd=0.0, steer_rate_cmd=0.0) -> dict:
    zero = _one(0.0)
    out = _bicycle_step(
        _Columns, zero, zero, zero, _one(v), zero, _one(steer), zero, _one(accel_cmd), _one(steer_rate_cmd)
    )
    names = ("x", "y", "heading", "v", "accel", "steer", "yaw_rate", "yaw_accel", "steer_rate")
    return {n: float(o[0]) for n, o in zip(names, out)}


def test_bicycle_lags_are_the_specs():
    out = _bicycle(v=10.0, accel_cmd=3.0, steer_rate_cmd=1.0)
    assert out["accel"] == pytest.approx(0.1 / (0.1 + 0.2) * 3.0)
    ideal_steer = 0.1 * 1.0
    assert out["steer_rate"] == pytest.approx(0.1 / (0.1 + 0.05) * ideal_steer / 0.1)
    assert out["steer"] == pytest.approx(0.1 / 0.15 * ideal_steer)
    # position and heading integrate with the old speed and old steering angle
    assert out["x"] == pytest.approx(1.0)
    assert out["heading"] == pytest.approx(0.0)
    assert out["v"] == pytest.approx(10.0 + 0.1 * 1.0)
    assert out["yaw_rate"] == pytest.approx(out["v"] * np.tan(out["steer"]) / C.EGO_WHEELBASE_M)
    states = simulate_reference(
        initial_ego_state(np.zeros(3), np.array([10.0, 0.3]), np.array([0.0, 0.2])), np.zeros((41, 3))
    )
    assert np.all(states[1:, [S.VELOCITY_Y, S.ACCELERATION_Y]] == 0.0)  # the bicycle has no lateral slip


def test_steering_is_clipped_to_sixty_degrees():
    assert _bicycle(steer=1.04, steer_rate_cmd=50.0)["steer"] == pytest.approx(np.pi / 3)


def test_initial_state_keeps_logged_lateral_values_and_zero_steering():
    state0 = initial_ego_state([1.0, 2.0, 0.3], [8.0, 0.2], [0.5, 1.5])
    sim = simulate_plan(state0, straight_plan(8.0))
    assert np.array_equal(sim[0], state0)
    assert sim[0, S.ACCELERATION_Y] == 1.5 and np.all(sim[1:, S.ACCELERATION_Y] == 0.0)
    assert state0[S.STEERING_ANGLE] == state0[S.ANGULAR_VELOCITY] == 0.0


def test_left_plan_turns_left_and_right_plan_turns_right():
    arc = lambda sign: Trajectory(
        np.array([[8 * np.sin(0.1 * k) * 5, sign * 40 * (1 - np.cos(0.1 * k)), sign * 0.1 * k] for k in range(1, 9)])
    )
    state0 = initial_ego_state([0.0, 0.0, 0.0], [8.0, 0.0], [0.0, 0.0])
    left, right = simulate_plan(state0, arc(1.0)), simulate_plan(state0, arc(-1.0))
    assert left[-1, S.HEADING] > 0.3 and left[-1, S.Y] > 1.0
    assert right[-1, S.HEADING] < -0.3 and right[-1, S.Y] < -1.0


def test_batch_equals_single_runs():
    state0 = initial_ego_state([0.0, 0.0, 0.0], [6.0, 0.0], [0.0, 0.0])
    plans = np.stack([straight_plan(v).poses for v in (2.0, 6.0, 9.0)])
    plans[1, :, 1] = np.linspace(0.2, 3.0, 8)
    batch = simulate_plan(state0, plans)
    for b in range(3):
        assert np.allclose(batch[b], simulate_plan(state0, Trajectory(plans[b])))


def test_velocity_fit_recovers_constant_speed():
    ref = interpolate_plan(np.zeros(3), straight_plan(12.0).poses, 0.5)[None]
    velocity, curvature = fit_velocity_and_curvature_profiles(ref)
    assert velocity.shape == (1, 40) and curvature.shape == (1, 40)
    assert np.allclose(velocity, 12.0, atol=1e-6) and np.allclose(curvature, 0.0, atol=1e-9)


def test_interpolation_holds_last_pose_for_short_plans_and_takes_shortest_arc():
    plan = np.array([[1.0, 0.0, 3.0], [2.0, 0.0, -3.0]])  # heading crosses +-pi
    ref = interpolate_plan(np.zeros(3), plan, 0.5)
    assert ref.shape == (41, 3)
    assert np.allclose(ref[10:], [2.0, 0.0, -3.0])
    mid = ref[7, 2]  # t = 0.7 s, between 3.0 and -3.0 through pi
    assert abs(abs(mid) - np.pi) < 0.2


def test_reference_shape_is_checked():
    with pytest.raises(ValueError, match="expected shape"):
        simulate_reference(np.zeros(11), np.zeros((40, 3)))


# --- equality with a plain implementation of NAVSIM's tracker (tests/core/navsim_reference_tracker.py) ----------
from evalkit.core.tracker import navsim_penalty_matrix  # noqa: E402
from tests.core import navsim_reference_tracker as plain  # noqa: E402

TOLERANCE = 1e-9
UTM_XY_TOLERANCE = 1e-8


def _cases(seed: int, per_kind: int):
    rng = np.random.default_rng(seed)
    return [(kind,) + plain.random_case(rng, kind) for kind in plain.KINDS for _ in range(per_kind)]


def _deviation(sim: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Per-column largest |difference|, headings compared on the circle."""
    diff = np.abs(sim - ref)
    diff[..., S.HEADING] = np.abs(
        np.arctan2(np.sin(sim[..., S.HEADING] - ref[..., S.HEADING]), np.cos(sim[..., S.HEADING] - ref[..., S.HEADING]))
    )
    return diff.reshape(-1, diff.shape[-1]).max(axis=0)


def test_penalty_matrix_is_navsims_overwritten_band_not_a_difference_matrix():
    # NAVSIM's _make_banded_difference_matrix writes +eye at [:, 1:], then -eye at [:, :-1]: the second write wins
    # everywhere but the last row's +1 (checked against batch_lqr_utils.py, main @ 0a380a9).
    expected = np.array([[-1.0, 0.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, -1.0, 1.0]])
    assert np.array_equal(navsim_penalty_matrix(3), expected)
    assert np.array_equal(navsim_penalty_matrix(38), plain.penalty_matrix(38))


def test_the_penalty_matters_a_textbook_difference_matrix_gives_another_velocity_profile():
    ref = plain._drive(2.0 + 2.5 * np.arange(41) * 0.1, np.zeros(41), np.zeros(3))
    navsim_v, _ = fit_velocity_and_curvature_profiles(ref[None])
    textbook_v, _ = plain.fit_profiles(ref, penalty=plain.textbook_difference_matrix)
    assert np.abs(navsim_v[0] - plain.fit_profiles(ref)[0]).max() < TOLERANCE
    # the textbook fit follows the ramp; NAVSIM's shrinks the accelerations towards 0 (up to ~1 m/s apart)
    assert np.abs(navsim_v[0] - textbook_v).max() > 0.1


def test_bicycle_integrates_with_navsims_float_step():
    assert C.BICYCLE_DT_S == 100_000 * 1e-6 and C.BICYCLE_DT_S < C.SIM_DT_S
    assert _bicycle(v=7.0)["x"] == 7.0 * 0.09999999999999999


@pytest.mark.parametrize("kind", plain.KINDS)
def test_every_kind_of_reference_equals_the_plain_implementation(kind):
    rng = np.random.default_rng(100 + plain.KINDS.index(kind))
    state, ref = plain.random_case(rng, kind)
    sim = simulate_reference(state, ref)
    dev = _deviation(sim, plain.simulate(state, ref))
    xy_tol = UTM_XY_TOLERANCE if abs(ref[0, 0]) > 1e5 else TOLERANCE
    assert dev[:2].max() < xy_tol and dev[2:].max() < TOLERANCE, (kind, dev)


def test_a_few_hundred_random_references_equal_the_plain_implementation_batched():
    cases = _cases(seed=13, per_kind=20)  # 16 kinds x 20 = 320 references
    states = np.stack([c[1] for c in cases])
    refs = np.stack([c[2] for c in cases])
    batched = simulate_reference(states, refs)
    worst = np.zeros(11)
    for b, (kind, state, ref) in enumerate(cases):
        dev = _deviation(batched[b], plain.simulate(state, ref))
        xy_tol = UTM_XY_TOLERANCE if abs(ref[0, 0]) > 1e5 else TOLERANCE
        assert dev[:2].max() < xy_tol and dev[2:].max() < TOLERANCE, (b, kind, dev)
        worst = np.maximum(worst, dev)
    assert np.isfinite(worst).all()


def test_the_comparison_can_fail_a_micrometre_shift_of_the_reference_is_caught():
    state, ref = plain.random_case(np.random.default_rng(3), "s_curve")
    sim = simulate_reference(state, ref)
    detuned = plain.simulate(state, ref + np.array([0.0, 1e-6, 0.0]))
    assert _deviation(sim, detuned).max() > TOLERANCE


def _curvature_inputs(cases):
    refs = np.stack([c[2] for c in cases])
    velocity, _ = fit_velocity_and_curvature_profiles(refs)
    return velocity, normalize_angle(np.diff(refs[..., 2], axis=1))


def test_the_tridiagonal_curvature_fit_is_navsims_pinv_fit_to_1e_12():
    """NAVSIM fits [kappa0, kappa rates] with pinv of a dense normal matrix; evalkit solves the same minimiser in the
    curvatures themselves (tridiagonal). Every reference kind, scalar rows and numpy columns alike."""
    velocity, heading_disp = _curvature_inputs(_cases(seed=21, per_kind=8))
    navsim = _fit_curvature_pinv(velocity, heading_disp, C.SIM_DT_S)
    scale = np.maximum(np.abs(navsim).max(axis=1, keepdims=True), 1e-6)
    for rows in (slice(0, 1), slice(0, _SCALAR_MAX_BATCH), slice(None)):
        ours = _fit_curvature(velocity[rows], heading_disp[rows], C.SIM_DT_S)
        assert (np.abs(ours - navsim[rows]) / scale[rows]).max() < 1e-12  # relative to each profile's size
    # the comparison can fail: a curvature-rate penalty 1 % off moves the profile far beyond 1e-12
    detuned = _fit_curvature_pinv(velocity * 1.01, heading_disp, C.SIM_DT_S)
    assert (np.abs(detuned - navsim) / scale).max() > 1e-6


def test_a_barely_moving_reference_is_fitted_with_navsims_pinv(monkeypatch):
    calls = []
    real = _fit_curvature_pinv

    def spy(velocity, heading_disp, dt):
        calls.append(len(velocity))
        return real(velocity, heading_disp, dt)

    monkeypatch.setattr("evalkit.core.tracker._fit_curvature_pinv", spy)
    moving, _ = _curvature_inputs(_cases(seed=5, per_kind=1))
    velocity = np.vstack([np.full((1, 40), 8.0), np.full((1, 40), 1e-7), moving[:6]])
    heading_disp = np.full_like(velocity, 1e-4)
    for rows in (slice(0, 2), slice(None)):  # scalar rows and numpy columns
        calls.clear()
        _fit_curvature(velocity[rows], heading_disp[rows], C.SIM_DT_S)
        assert calls == [1], "only the 1e-7 m/s reference (condition number >> 1e8) goes to pinv"
    assert CURVATURE_FIT_MAX_CONDITION == 1e8


def test_small_batches_step_as_floats_and_equal_the_numpy_columns():
    cases = _cases(seed=8, per_kind=1)
    states, refs = np.stack([c[1] for c in cases]), np.stack([c[2] for c in cases])
    columns = simulate_reference(states, refs)  # 16 references: numpy columns
    for b in range(0, len(cases), _SCALAR_MAX_BATCH):
        rows = simulate_reference(states[b : b + _SCALAR_MAX_BATCH], refs[b : b + _SCALAR_MAX_BATCH])
        dev = _deviation(rows, columns[b : b + _SCALAR_MAX_BATCH])
        assert dev[:2].max() < UTM_XY_TOLERANCE and dev[2:].max() < 1e-12, dev
