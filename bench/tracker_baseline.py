"""The ego tracker as it was before the speed issue (issue 16), kept unchanged as ``bench/tracker.py``'s baseline.

Not imported by evalkit: it is the peer the optimised :mod:`evalkit.core.tracker` is timed against and compared to.
Only what the speed issue replaced is here (the profile fit, the LQR, the bicycle step and the rollout loop); the
interpolation and the penalty matrix are the tracker's own.
"""

from __future__ import annotations

import numpy as np

from evalkit.core import constants as C
from evalkit.core.frames import normalize_angle, principal_value
from evalkit.core.tracker import navsim_penalty_matrix
from evalkit.core.types import STATE_SIZE
from evalkit.core.types import StateIndex as S


# --- reference profile fit (batch_lqr_utils) -----------------------------------------------------
# Every product below is taken in the order NAVSIM takes it (pinv(A^T A + penalty) @ A^T, then @ y; the LQR gains
# as -1 / (B^T Q B + R) times B^T Q x): the rollout is meant to equal NAVSIM's to the last bit, not just closely.
def _profile(initial: np.ndarray, derivatives: np.ndarray, dt: float) -> np.ndarray:
    cumsum = np.cumsum(derivatives * dt, axis=-1)
    return initial[..., None] + np.pad(cumsum, [(0, 0), (1, 0)])


def _least_squares(lhs_matrix: np.ndarray, penalty: np.ndarray, target: np.ndarray) -> np.ndarray:
    """x = pinv(A^T A + penalty) A^T y per batch row, with NAVSIM's association of the products."""
    a_t = lhs_matrix.transpose(0, 2, 1)
    normal = np.einsum("bij, bjk -> bik", a_t, lhs_matrix) + penalty
    return np.einsum("bij, bj -> bi", np.einsum("bij, bjk -> bik", np.linalg.pinv(normal), a_t), target)


def fit_velocity_and_curvature_profiles(poses: np.ndarray, dt: float = C.SIM_DT_S) -> tuple[np.ndarray, np.ndarray]:
    """Velocity [m/s] and curvature [1/m] profiles (B, M) from M + 1 reference poses (B, M + 1, 3).

    Two regularised least-squares fits: displacement = (v0 + sum a dt) cos(heading) dt with NAVSIM's penalty
    1e-4 |R [v0, a]|^2 (:func:`navsim_penalty_matrix`), then heading change = v (kappa0 + sum kappa_rate dt) dt with a
    curvature-rate penalty 1e-2 (and 1e-10 on kappa0).
    """
    diffs = np.diff(poses, axis=1)
    xy_disp = diffs[..., :2]
    heading_disp = normalize_angle(diffs[..., 2])
    batch, m, _ = xy_disp.shape

    # velocity / acceleration: unknowns [v0, a_0 .. a_{m-2}]
    y = xy_disp.reshape(batch, -1)
    col = np.zeros_like(y)
    col[:, 0::2] = np.cos(poses[:, :-1, 2])
    col[:, 1::2] = np.sin(poses[:, :-1, 2])
    a_mat = np.repeat(col[..., None] * dt**2, m, axis=2)
    a_mat[..., 0] = col * dt
    strictly_upper = np.repeat(np.triu(np.ones((m, m), dtype=bool), k=1), 2, axis=0)
    a_mat[:, strictly_upper] = 0.0
    band = navsim_penalty_matrix(m - 2)
    reg = np.block([np.zeros((len(band), 1)), band])
    # NAVSIM forms R^T R once per batch row; its entries are small integers, exact in any order, so once is enough.
    penalty = C.LQR_JERK_PENALTY * (reg.T @ reg)
    sol = _least_squares(a_mat, penalty, y)
    velocity = _profile(sol[:, 0], sol[:, 1:], dt)

    # curvature / curvature rate: unknowns [kappa0, kappa_rate_0 .. kappa_rate_{m-2}]
    k_mat = np.repeat(np.tri(m)[None], batch, axis=0)
    k_mat[:, :, 0] = velocity * dt
    k_mat[:, 1:, 1:] *= (velocity[:, 1:] * dt**2)[:, :, None]
    q = C.LQR_CURVATURE_RATE_PENALTY * np.eye(m)
    q[0, 0] = C.LQR_INITIAL_CURVATURE_PENALTY
    sol = _least_squares(k_mat, q, heading_disp)
    curvature = _profile(sol[:, 0], sol[:, 1:], dt)
    return velocity, curvature


# --- tracker --------------------------------------------------------------------------------------
def _lateral_composition(v_lin: np.ndarray, kappa: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The 10 Euler steps of the lateral error dynamics composed into x_N = A x_0 + B u + g: (A, B, g)."""
    dt, horizon = C.SIM_DT_S, C.LQR_TRACKING_HORIZON
    batch = v_lin.shape[0]
    in_matrix = np.zeros((3, 1))
    in_matrix[2] = dt
    a_total = np.tile(np.eye(3), (batch, 1, 1))
    b_total = np.zeros((batch, 3, 1))
    g_total = np.zeros((batch, 3))
    for step in range(horizon):
        a_step = np.tile(np.eye(3), (batch, 1, 1))
        a_step[:, 0, 1] = v_lin[:, step] * dt
        a_step[:, 1, 2] = v_lin[:, step] * dt / C.EGO_WHEELBASE_M
        affine = np.zeros((batch, 3))
        affine[:, 1] = -v_lin[:, step] * kappa[:, step] * dt
        a_total = np.einsum("bij, bjk -> bik", a_step, a_total)
        b_total = np.einsum("bij, bjk -> bik", a_step, b_total) + in_matrix
        g_total = np.einsum("bij, bj -> bi", a_step, g_total) + affine
    return a_total, b_total, g_total


def _lqr_commands(
    states: np.ndarray, reference: np.ndarray, velocity_profile: np.ndarray, curvature_profile: np.ndarray, k: int
) -> tuple[np.ndarray, np.ndarray]:
    """Acceleration [m/s^2] and steering-rate [rad/s] commands (B,) at step k."""
    dt, horizon = C.SIM_DT_S, C.LQR_TRACKING_HORIZON
    batch, num_profile = velocity_profile.shape
    ref_pose = reference[:, k]
    dx = states[:, S.X] - ref_pose[:, 0]
    dy = states[:, S.Y] - ref_pose[:, 1]
    lateral_error = -dx * np.sin(ref_pose[:, 2]) + dy * np.cos(ref_pose[:, 2])
    heading_error = normalize_angle(states[:, S.HEADING] - ref_pose[:, 2])
    v_now = states[:, S.VELOCITY_X]
    lateral_state = np.stack([lateral_error, heading_error, states[:, S.STEERING_ANGLE]], axis=-1)

    ref_idx = min(k + horizon, num_profile - 1)
    v_ref = velocity_profile[:, ref_idx]
    kappa = np.zeros((batch, horizon))
    n_ref = ref_idx - k
    kappa[:, :n_ref] = curvature_profile[:, k:ref_idx]
    if n_ref < horizon:
        kappa[:, n_ref:] = curvature_profile[:, ref_idx, None]

    accel = np.zeros(batch)
    steer_rate = np.zeros(batch)
    stop = (v_ref <= C.LQR_STOPPING_VELOCITY_MPS) & (v_now <= C.LQR_STOPPING_VELOCITY_MPS)
    accel[stop] = -C.LQR_STOPPING_GAIN * (v_now[stop] - v_ref[stop])

    go = ~stop
    if np.any(go):
        b_lon, q_lon = horizon * dt, C.LQR_Q_LONGITUDINAL
        inverse = -1.0 / (b_lon * q_lon * b_lon + C.LQR_R_LONGITUDINAL)
        accel[go] = inverse * b_lon * q_lon * (v_now[go] - v_ref[go])

        v_lin = _profile(v_now[go], np.repeat(accel[go, None], horizon, axis=1), dt)[:, :horizon]
        a_total, b_total, g_total = _lateral_composition(v_lin, kappa[go])
        zero_input_error = np.einsum("bij, bj -> bi", a_total, lateral_state[go]) + g_total
        zero_input_error[:, 1:] = normalize_angle(zero_input_error[:, 1:])
        bt_q = np.einsum("bij, jk -> bik", b_total.transpose(0, 2, 1), np.diag(C.LQR_Q_LATERAL))
        inverse = -1.0 / (np.einsum("bij, bji -> bi", bt_q, b_total) + np.diag([C.LQR_R_LATERAL]))
        steer_rate[go] = (inverse * np.einsum("bij, bj -> bi", bt_q, zero_input_error))[:, 0]
    return accel, steer_rate


def _bicycle_step(states: np.ndarray, accel_cmd: np.ndarray, steer_rate_cmd: np.ndarray) -> np.ndarray:
    """One Euler step (0.1 s, as NAVSIM's float :data:`~evalkit.core.constants.BICYCLE_DT_S`) of NAVSIM's kinematic
    bicycle with first-order command lags."""
    dt, wheelbase = C.BICYCLE_DT_S, C.EGO_WHEELBASE_M
    accel_prev = states[:, S.ACCELERATION_X]
    steer_prev = states[:, S.STEERING_ANGLE]
    accel = dt / (dt + C.BICYCLE_ACCEL_TIME_CONSTANT_S) * (accel_cmd - accel_prev) + accel_prev
    steer_ideal = dt * steer_rate_cmd + steer_prev
    steer_lagged = dt / (dt + C.BICYCLE_STEERING_TIME_CONSTANT_S) * (steer_ideal - steer_prev) + steer_prev
    steer_rate = (steer_lagged - steer_prev) / dt

    v, heading = states[:, S.VELOCITY_X], states[:, S.HEADING]
    out = states.copy()
    out[:, S.X] = states[:, S.X] + v * np.cos(heading) * dt
    out[:, S.Y] = states[:, S.Y] + v * np.sin(heading) * dt
    out[:, S.HEADING] = principal_value(heading + v * np.tan(steer_prev) / wheelbase * dt)
    out[:, S.VELOCITY_X] = v + accel * dt
    out[:, S.VELOCITY_Y] = 0.0
    out[:, S.ACCELERATION_X] = accel
    out[:, S.ACCELERATION_Y] = 0.0
    out[:, S.STEERING_ANGLE] = np.clip(
        steer_prev + steer_rate * dt, -C.BICYCLE_MAX_STEERING_RAD, C.BICYCLE_MAX_STEERING_RAD
    )
    out[:, S.ANGULAR_VELOCITY] = out[:, S.VELOCITY_X] * np.tan(out[:, S.STEERING_ANGLE]) / wheelbase
    out[:, S.ANGULAR_ACCELERATION] = (out[:, S.ANGULAR_VELOCITY] - states[:, S.ANGULAR_VELOCITY]) / dt
    out[:, S.STEERING_RATE] = steer_rate
    return out


def simulate_reference(initial_state: np.ndarray, reference_poses: np.ndarray) -> np.ndarray:
    """Simulated states (B, 41, 11) tracking reference rear-axle world poses (B, 41, 3) or (41, 3).

    ``initial_state`` is one (11,) state shared by all proposals, or (B, 11). Index 0 of the output is the initial
    state unchanged (so it keeps its logged lateral velocity and acceleration).
    """
    reference = np.asarray(reference_poses, dtype=np.float64)
    squeeze = reference.ndim == 2
    if squeeze:
        reference = reference[None]
    if reference.shape[1:] != (C.NUM_SIM_STATES, 3):
        raise ValueError(f"reference poses: expected shape (B, {C.NUM_SIM_STATES}, 3), got {reference.shape}")
    batch = reference.shape[0]
    initial = np.broadcast_to(np.asarray(initial_state, dtype=np.float64), (batch, STATE_SIZE))
    velocity_profile, curvature_profile = fit_velocity_and_curvature_profiles(reference)
    states = np.zeros((batch, C.NUM_SIM_STATES, STATE_SIZE))
    states[:, 0] = initial
    for k in range(C.NUM_SIM_STEPS):
        accel, steer_rate = _lqr_commands(states[:, k], reference, velocity_profile, curvature_profile, k)
        states[:, k + 1] = _bicycle_step(states[:, k], accel, steer_rate)
    return states[0] if squeeze else states
