"""The conversion's kinematic rules, on signals whose answer is known."""

import numpy as np
import pytest

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M
from evalkit.scenarios.recorded.kinematics import body_frame_derivatives, centre_to_rear_axle, resample

T = np.arange(61) * 0.1


def test_the_rear_axle_is_the_centre_moved_back_along_the_heading():
    centre = np.array([[10.0, 5.0, np.pi / 2], [0.0, 0.0, 0.0]])
    rear = centre_to_rear_axle(centre)
    assert rear[0] == pytest.approx([10.0, 5.0 - EGO_REAR_AXLE_TO_CENTER_M, np.pi / 2])
    assert rear[1] == pytest.approx([-1.461, 0.0, 0.0], abs=1e-3)


def test_constant_acceleration_along_a_heading_is_recovered_exactly():
    """x = v0 t + a t^2 / 2 along heading 30 degrees: a cubic filter is exact on a quadratic, edges included."""
    v0, a, h = 5.0, 1.5, np.radians(30)
    s = v0 * T + 0.5 * a * T**2
    pose = np.column_stack([s * np.cos(h), s * np.sin(h), np.full_like(T, h)])
    velocity, acceleration = body_frame_derivatives(pose)
    assert velocity[:, 0] == pytest.approx(v0 + a * T, abs=1e-9)
    assert velocity[:, 1] == pytest.approx(0.0, abs=1e-9)
    assert acceleration[:, 0] == pytest.approx(a, abs=1e-9)


def test_a_circle_at_constant_speed_has_the_centripetal_acceleration_to_the_left():
    """Counter-clockwise at 10 m/s on a 50 m radius: lateral acceleration v^2 / r = 2 m/s^2 to the left (+y of the
    body frame), none along the heading."""
    v, r = 10.0, 50.0
    phi = v * T / r
    pose = np.column_stack([r * np.sin(phi), r - r * np.cos(phi), phi])
    velocity, acceleration = body_frame_derivatives(pose)
    middle = slice(5, -5)
    assert velocity[middle, 0] == pytest.approx(v, rel=1e-3)
    assert acceleration[middle, 1] == pytest.approx(v**2 / r, rel=1e-2)
    assert acceleration[middle, 0] == pytest.approx(0.0, abs=0.02)


def test_a_logged_velocity_is_taken_and_differentiated():
    pose = np.column_stack([T * 3.0, np.zeros_like(T), np.zeros_like(T)])
    world_velocity = np.column_stack([2.0 + 0.5 * T, np.zeros_like(T)])  # the log says otherwise than the positions
    velocity, acceleration = body_frame_derivatives(pose, world_velocity)
    assert velocity[:, 0] == pytest.approx(2.0 + 0.5 * T)
    assert acceleration[:, 0] == pytest.approx(0.5, abs=1e-9)


def test_smoothing_keeps_position_noise_out_of_the_jerk():
    """Why the rule smooths: 2 cm of position noise on a steady 10 m/s drive. Plain second differences give
    accelerations of several m/s^2 (HC's bound is -4.05 ... 2.40); the filter stays within a fraction of that."""
    rng = np.random.default_rng(0)
    pose = np.column_stack([10.0 * T + rng.normal(0, 0.02, len(T)), np.zeros_like(T), np.zeros_like(T)])
    _, acceleration = body_frame_derivatives(pose)
    plain = np.diff(pose[:, 0], 2) / 0.1**2
    assert np.abs(plain).max() > 4.0
    assert np.abs(acceleration[:, 0]).max() < 0.5 * np.abs(plain).max()


def test_resampling_takes_the_short_way_round_the_heading():
    times = np.array([0.0, 0.2])
    pose = np.array([[0.0, 0.0, np.pi - 0.1], [2.0, 0.0, -np.pi + 0.1]])
    out = resample(times, pose, np.array([0.0, 0.1, 0.2]))
    assert out[:, 0] == pytest.approx([0.0, 1.0, 2.0])
    assert abs(abs(out[1, 2]) - np.pi) < 1e-9  # through pi, not through 0
    with pytest.raises(ValueError, match="strictly increasing"):
        resample(np.array([0.0, 0.0]), pose, np.array([0.0]))


def test_a_track_too_short_for_a_derivative_is_refused():
    with pytest.raises(ValueError, match="at least 3"):
        body_frame_derivatives(np.zeros((2, 3)))
