"""NAVSIM's ego simulation: LQR tracker + kinematic bicycle at 10 Hz, batched over proposals in numpy.

A re-implementation of ``PDMSimulator.simulate_proposals`` (``BatchLQRTracker`` + ``BatchKinematicBicycleModel``)
as ``docs/spec.md`` §1.1-1.4 describes it, and as NAVSIM's code computes it where the two differ
(the velocity fit's penalty matrix, §1.3; the bicycle's float step). Frames: every pose is a **rear-axle** pose in the **world**
frame; velocities and accelerations are in the ego body frame. Constants live in :mod:`evalkit.core.constants`.

Public entry points:

* :func:`initial_ego_state` - the 11-value state at t = 0 from a logged pose, velocity and acceleration;
* :func:`interpolate_plan` - 8 planned poses (ego frame) to 41 world reference poses at 0.1 s;
* :func:`simulate_reference` - 41 reference poses to 41 simulated states;
* :func:`simulate_plan` - both steps at once.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from evalkit.core import constants as C
from evalkit.core.frames import normalize_angle, relative_to_absolute_poses
from evalkit.core.types import STATE_SIZE, Trajectory
from evalkit.core.types import StateIndex as S


def initial_ego_state(
    pose_world: np.ndarray, velocity_body_mps: np.ndarray, acceleration_body_mps2: np.ndarray
) -> np.ndarray:
    """The 11-value state at t = 0 (rear axle). Steering angle and rate, yaw rate and yaw acceleration are 0,
    as NAVSIM builds the state with nuPlan's defaults (``ego_status_to_ego_state``)."""
    state = np.zeros(STATE_SIZE, dtype=np.float64)
    state[[S.X, S.Y, S.HEADING]] = np.asarray(pose_world, dtype=np.float64)
    state[[S.VELOCITY_X, S.VELOCITY_Y]] = np.asarray(velocity_body_mps, dtype=np.float64)
    state[[S.ACCELERATION_X, S.ACCELERATION_Y]] = np.asarray(acceleration_body_mps2, dtype=np.float64)
    return state


def interpolate_plan(initial_pose_world: np.ndarray, poses_local: np.ndarray, interval_s: float) -> np.ndarray:
    """Reference poses (B, 41, 3) in the world frame at t = 0.0, 0.1, ..., 4.0 s.

    ``poses_local`` (B, N, 3) or (N, 3) are planned rear-axle poses in the ego frame of ``initial_pose_world``
    at t = interval_s, 2 * interval_s, ... As nuPlan's ``InterpolatedTrajectory``: the initial pose is prepended,
    x and y are linear in time, heading takes the shortest arc, and sample times past the plan's end hold its last
    pose.
    """
    poses_local = np.asarray(poses_local, dtype=np.float64)
    squeeze = poses_local.ndim == 2
    if squeeze:
        poses_local = poses_local[None]
    batch, num_poses, _ = poses_local.shape
    initial = np.asarray(initial_pose_world, dtype=np.float64)
    poses_world = relative_to_absolute_poses(initial, poses_local)
    knots = np.concatenate([np.broadcast_to(initial, (batch, 1, 3)), poses_world], axis=1)
    knot_t = np.arange(num_poses + 1) * interval_s
    sample_t = np.minimum(np.arange(C.NUM_SIM_STATES) * C.SIM_DT_S, knot_t[-1])
    out = np.empty((batch, C.NUM_SIM_STATES, 3), dtype=np.float64)
    headings = np.unwrap(knots[..., 2], axis=1)
    for b in range(batch):
        out[b, :, 0] = np.interp(sample_t, knot_t, knots[b, :, 0])
        out[b, :, 1] = np.interp(sample_t, knot_t, knots[b, :, 1])
        out[b, :, 2] = normalize_angle(np.interp(sample_t, knot_t, headings[b]))
    return out[0] if squeeze else out


# --- reference profile fit (batch_lqr_utils) -----------------------------------------------------
# NAVSIM's two fits, regrouped where that saves work: one velocity-fit operator for every reference, and the curvature
# fit as the tridiagonal system it is (NAVSIM's pinv form kept for nearly singular references); the rollouts equal
# NAVSIM's plain tracker within 1e-9 (in practice ~1e-12).
def _profile(initial: np.ndarray, derivatives: np.ndarray, dt: float) -> np.ndarray:
    out = np.empty(derivatives.shape[:-1] + (derivatives.shape[-1] + 1,))
    out[..., 0] = initial
    out[..., 1:] = initial[..., None] + np.cumsum(derivatives * dt, axis=-1)
    return out


def navsim_penalty_matrix(rows: int) -> np.ndarray:
    """The (rows, rows + 1) matrix NAVSIM's velocity fit penalises with (``_make_banded_difference_matrix``).

    Its docstring promises a difference matrix, but the code writes the +1 band and then overwrites it with the -1
    band: the result is -I with a single +1 at (rows - 1, rows). So the fit penalises the accelerations themselves
    (a_0 ... a_{n-1}, and a_{n-1} - a_n in the last row), not their differences. ``docs/spec.md`` §1.3.
    """
    band = np.zeros((rows, rows + 1), dtype=np.float64)
    eye = np.eye(rows, dtype=np.float64)
    band[:, 1:] = eye
    band[:, :-1] = -eye  # overwrites every +1 but the last row's, as NAVSIM does
    return band


def _least_squares(lhs_matrix: np.ndarray, penalty: np.ndarray, target: np.ndarray) -> np.ndarray:
    """x = pinv(A^T A + penalty) A^T y per batch row (NAVSIM's pinv; A^T y first, which saves a matrix product)."""
    a_t = lhs_matrix.transpose(0, 2, 1)
    normal = a_t @ lhs_matrix + penalty
    return (np.linalg.pinv(normal) @ (a_t @ target[..., None]))[..., 0]


@functools.lru_cache(maxsize=4)
def velocity_fit_operator(m: int, dt: float = C.SIM_DT_S) -> np.ndarray:
    """pinv(A^T A + 1e-4 R^T R) (m, m) of the velocity fit, which is one matrix for every reference.

    Pose i contributes two rows to A, cos(h_i) w_i and sin(h_i) w_i with w_i = [dt, dt^2 (i times), 0 ...], so
    A^T A = sum_i (cos^2 + sin^2) w_i w_i^T = W^T W whatever the headings: NAVSIM inverts the same matrix (to
    rounding) for every proposal. Its condition number is 4.5e3 at m = 40; the rollouts stay within 1e-9 of the plain
    per-proposal pinv (``tests/core/test_tracker.py``)."""
    w = dt**2 * np.tri(m)
    w[:, 0] = dt
    band = navsim_penalty_matrix(m - 2)
    reg = np.block([np.zeros((len(band), 1)), band])
    operator = np.linalg.pinv(w.T @ w + C.LQR_JERK_PENALTY * (reg.T @ reg))
    operator.setflags(write=False)
    return operator


_SCALAR_MAX_BATCH = 4
"""Batches up to this size are fitted and stepped as Python floats row by row (measured crossover: ``bench/tracker.py``)."""


CURVATURE_FIT_MAX_CONDITION = 1e8
"""Above this bound on the curvature system's condition number (an ego that barely moves over the 4 s) a reference's
curvature is fitted with NAVSIM's pinv instead of the tridiagonal solve."""


def _fit_curvature(velocity: np.ndarray, heading_disp: np.ndarray, dt: float) -> np.ndarray:
    """Curvature profiles (B, M) [1/m] of NAVSIM's second fit: heading change_i = v_i dt c_i, penalised by
    1e-2 |kappa rate|^2 and 1e-10 kappa0^2, with the rates (c_j - c_{j-1}) / dt.

    NAVSIM solves it for [kappa0, rates] with ``pinv`` of a dense (M, M) normal matrix. Written in the curvatures c
    themselves the same minimiser solves a symmetric tridiagonal system (diagonal (v_i dt)^2 + mu * neighbours,
    off-diagonal -mu, mu = 1e-2 / dt^2, + 1e-10 at c_0), which is nonsingular (so NAVSIM's pinv is its inverse) and
    diagonally dominant (so elimination without pivoting is stable). It is solved for every row at once; the same
    elimination on a right-hand side of ones gives ||inv||_inf exactly (the matrix is an M-matrix, its inverse >= 0),
    hence the condition number, and the rows above :data:`CURVATURE_FIT_MAX_CONDITION` are refitted with NAVSIM's
    pinv. On the fidelity corpus the two agree to 3e-13 relative (``tests/core/test_tracker.py``)."""
    batch, m = velocity.shape
    mu, eps = C.LQR_CURVATURE_RATE_PENALTY / dt**2, C.LQR_INITIAL_CURVATURE_PENALTY
    w = (velocity * dt).T  # (M, B): the elimination runs along the profile
    diag = w * w + 2.0 * mu
    diag[0] += eps - mu
    diag[-1] -= mu
    rhs = w * heading_disp.T
    if batch <= _SCALAR_MAX_BATCH:  # row by row in floats, as the rollout (see :class:`_Floats`)
        solved = [_tridiagonal_solve(diag[:, b].tolist(), rhs[:, b].tolist(), mu) for b in range(batch)]
        curvature = np.array([row[0] for row in solved])
        inverse_norm = np.array([max(row[1]) for row in solved])
    else:
        solution, ones = _tridiagonal_solve(list(diag), list(rhs), mu)
        curvature, inverse_norm = np.array(solution).T, np.max(ones, axis=0)
    condition = (diag.max(axis=0) + 2.0 * mu) * inverse_norm
    delicate = np.flatnonzero(condition > CURVATURE_FIT_MAX_CONDITION)
    if len(delicate):
        curvature[delicate] = _fit_curvature_pinv(velocity[delicate], heading_disp[delicate], dt)
    return curvature


def _tridiagonal_solve(diag: list, rhs: list, mu: float) -> tuple[list, list]:
    """Solve T c = rhs and T z = 1 by elimination, T symmetric tridiagonal with diagonal ``diag`` and off-diagonal
    -mu; the entries are floats or (B,) rows alike. Returns (c, z) as lists of entries."""
    m = len(diag)
    upper, solution, ones = [0.0] * m, [0.0] * m, [0.0] * m
    denom = diag[0]
    upper[0], solution[0], ones[0] = -mu / denom, rhs[0] / denom, 1.0 / denom
    for i in range(1, m):
        denom = diag[i] + mu * upper[i - 1]
        upper[i] = -mu / denom
        solution[i] = (rhs[i] + mu * solution[i - 1]) / denom
        ones[i] = (1.0 + mu * ones[i - 1]) / denom
    for i in range(m - 2, -1, -1):
        solution[i] = solution[i] - upper[i] * solution[i + 1]
        ones[i] = ones[i] - upper[i] * ones[i + 1]
    return solution, ones


def _fit_curvature_pinv(velocity: np.ndarray, heading_disp: np.ndarray, dt: float) -> np.ndarray:
    """NAVSIM's own form of the curvature fit: pinv of the normal matrix in [kappa0, kappa rates]."""
    batch, m = velocity.shape
    k_mat = np.repeat(np.tri(m)[None], batch, axis=0)
    k_mat[:, :, 0] = velocity * dt
    k_mat[:, 1:, 1:] *= (velocity[:, 1:] * dt**2)[:, :, None]
    q = C.LQR_CURVATURE_RATE_PENALTY * np.eye(m)
    q[0, 0] = C.LQR_INITIAL_CURVATURE_PENALTY
    sol = _least_squares(k_mat, q, heading_disp)
    return _profile(sol[:, 0], sol[:, 1:], dt)


def fit_velocity_and_curvature_profiles(poses: np.ndarray, dt: float = C.SIM_DT_S) -> tuple[np.ndarray, np.ndarray]:
    """Velocity [m/s] and curvature [1/m] profiles (B, M) from M + 1 reference poses (B, M + 1, 3).

    Two regularised least-squares fits: displacement = (v0 + sum a dt) cos(heading) dt with NAVSIM's penalty
    1e-4 |R [v0, a]|^2 (:func:`navsim_penalty_matrix`), then heading change = v (kappa0 + sum kappa_rate dt) dt with a
    curvature-rate penalty 1e-2 (and 1e-10 on kappa0).
    """
    diffs = np.diff(poses, axis=1)
    heading_disp = normalize_angle(diffs[..., 2])
    batch, m, _ = diffs.shape

    # velocity / acceleration: unknowns [v0, a_0 .. a_{m-2}]; A^T y from each displacement along its heading
    along = np.cos(poses[:, :-1, 2]) * diffs[..., 0] + np.sin(poses[:, :-1, 2]) * diffs[..., 1]
    a_t_y = dt**2 * np.cumsum(along[:, ::-1], axis=1)[:, ::-1]  # column j >= 1 (a_{j-1}) sees poses i >= j
    a_t_y[:, 0] = dt * along.sum(axis=1)
    sol = a_t_y @ velocity_fit_operator(m, dt).T
    velocity = _profile(sol[:, 0], sol[:, 1:], dt)

    curvature = _fit_curvature(velocity, heading_disp, dt)
    return velocity, curvature


# --- tracker --------------------------------------------------------------------------------------
# NAVSIM's LQR composes, at each of the 40 steps, 10 Euler steps of the lateral error dynamics
# x <- M_j x + [0, 0, dt] u + [0, c_j, 0], M_j = I + a_j E01 + b_j E12, with a_j = v_j dt, b_j = v_j dt / L,
# c_j = -v_j kappa_j dt and v_j = v + j alpha (the speed under the longitudinal command, alpha = accel dt). The
# matrices are unit upper-triangular, so the composition x_10 = A x_0 + B u + g has a closed form: A01 = sum a_j,
# A12 = sum b_j, A02 = sum_{i > j} a_i b_j, B = dt sum_j (suffix products) and g = sum_j c_j (suffix sums); every
# term is a quadratic in (v, alpha) with coefficients that depend only on the horizon (and, for g, on the
# reference curvature, precomputed for all steps). The plain 10-product loop is ``bench/tracker_baseline.py``;
# both equal NAVSIM's plain tracker within 1e-9 (``tests/core/test_tracker.py``).
def _horizon_sums(horizon: int) -> dict[str, np.ndarray | float]:
    j = np.arange(horizon, dtype=np.float64)
    after_v = horizon - 1 - j  # a_after_j = dt (after_v_j v + after_alpha_j alpha): sum_{i > j} (v + i alpha)
    after_alpha = np.array([float(np.arange(k + 1, horizon).sum()) for k in range(horizon)])
    return {
        "j": j,
        "after_v": after_v,
        "after_alpha": after_alpha,
        "cross": after_v * j + after_alpha,  # coefficient of v alpha in (after_v v + after_alpha alpha)(v + j alpha)
        "alpha2": after_alpha * j,
        "sum_j": float(j.sum()),
        "sum_j2": float((j * j).sum()),
    }


_SUMS = _horizon_sums(C.LQR_TRACKING_HORIZON)


class _Schedule:
    """What the LQR needs of the reference at every step k, computed once per rollout, as (steps, B) arrays: the
    reference pose and its sin and cos, the velocity target and the curvature sums of the 10-step window
    (``kappa_j = curvature[min(k + j, M - 1)]``, as NAVSIM pads the window with the last profile value)."""

    FIELDS = (
        "ref_x",
        "ref_y",
        "ref_heading",
        "ref_sin",
        "ref_cos",
        "v_ref",
        "kappa_v2",
        "kappa_cross",
        "kappa_alpha2",
        "kappa_sum",
        "kappa_j",
    )

    def __init__(self, reference: np.ndarray, velocity_profile: np.ndarray, curvature_profile: np.ndarray):
        horizon, num_profile = C.LQR_TRACKING_HORIZON, velocity_profile.shape[1]
        steps = np.arange(C.NUM_SIM_STEPS)
        self.ref_x, self.ref_y, self.ref_heading = (reference[:, : C.NUM_SIM_STEPS, i].T.copy() for i in range(3))
        self.ref_sin, self.ref_cos = np.sin(self.ref_heading), np.cos(self.ref_heading)
        self.v_ref = velocity_profile[:, np.minimum(steps + horizon, num_profile - 1)].T.copy()
        window = curvature_profile[:, np.minimum(steps[:, None] + _SUMS["j"][None, :], num_profile - 1).astype(int)]
        self.kappa_v2 = (window @ _SUMS["after_v"]).T.copy()
        self.kappa_cross = (window @ _SUMS["cross"]).T.copy()
        self.kappa_alpha2 = (window @ _SUMS["alpha2"]).T.copy()
        self.kappa_sum = window.sum(axis=-1).T.copy()
        self.kappa_j = (window @ _SUMS["j"]).T.copy()

    def row(self, b: int) -> _Schedule:
        """Proposal b's schedule with every field as a list of Python floats (for :class:`_Floats`)."""
        one = object.__new__(_Schedule)
        for name in self.FIELDS:
            setattr(one, name, getattr(self, name)[:, b].tolist())
        return one


class _Columns:
    """The operations of one step on state columns (B,) numpy arrays."""

    sin, cos, tan, atan2, where, clip = (
        np.sin,
        np.cos,
        np.tan,
        np.arctan2,
        staticmethod(np.where),
        staticmethod(np.clip),
    )


class _Floats:
    """The same operations on one proposal's Python floats: a small batch steps row by row, because a numpy call on a
    (1,) array costs ~20x a float operation. IEEE doubles either way, and the same libm on the machines measured (the
    two paths agree to the last bit there; ``tests/core/test_tracker.py`` holds them within 1e-12)."""

    sin, cos, tan, atan2 = math.sin, math.cos, math.tan, math.atan2

    @staticmethod
    def where(condition, if_true, if_false):
        return if_true if condition else if_false

    @staticmethod
    def clip(value, low, high):
        return min(max(value, low), high)


def _wrap(xp, angle):
    """NAVSIM's ``normalize_angle`` (:func:`evalkit.core.frames.normalize_angle`) on either kind of column."""
    return xp.atan2(xp.sin(angle), xp.cos(angle))


_DT, _L, _H = C.SIM_DT_S, C.EGO_WHEELBASE_M, C.LQR_TRACKING_HORIZON
_Q0, _Q1, _Q2 = C.LQR_Q_LATERAL
_LON_GAIN = (
    -1.0 / (_H * _DT * C.LQR_Q_LONGITUDINAL * _H * _DT + C.LQR_R_LONGITUDINAL) * (_H * _DT) * C.LQR_Q_LONGITUDINAL
)
# the coefficients of (v^2, v alpha, alpha^2) in A02 and B0, and of (v, alpha) in A01 and B1, as Python floats
_A02 = tuple(
    (np.array([_SUMS["after_v"].sum(), _SUMS["cross"].sum(), _SUMS["alpha2"].sum()]) * _DT * _DT / _L).tolist()
)
_B0 = tuple(
    (
        np.array(
            [
                (_SUMS["j"] * _SUMS["after_v"]).sum(),
                (_SUMS["j"] * _SUMS["cross"]).sum(),
                (_SUMS["j"] * _SUMS["alpha2"]).sum(),
            ]
        )
        * _DT
        * _DT
        * _DT
        / _L
    ).tolist()
)
_A01 = (_H * _DT, _SUMS["sum_j"] * _DT)
_B1 = (_SUMS["sum_j"] * _DT * _DT / _L, _SUMS["sum_j2"] * _DT * _DT / _L)
_B2 = _DT * _H
_STEER_DENOM_CONST = _Q2 * _B2 * _B2 + C.LQR_R_LATERAL


def _lqr_commands(xp, x, y, heading, v_now, steering, plan: _Schedule, k: int):
    """Acceleration [m/s^2] and steering-rate [rad/s] commands at step k from the state's columns (B,) or floats."""
    lateral_error = -(x - plan.ref_x[k]) * plan.ref_sin[k] + (y - plan.ref_y[k]) * plan.ref_cos[k]
    heading_error = _wrap(xp, heading - plan.ref_heading[k])
    v_ref = plan.v_ref[k]
    stop = (v_ref <= C.LQR_STOPPING_VELOCITY_MPS) & (v_now <= C.LQR_STOPPING_VELOCITY_MPS)
    accel_go = _LON_GAIN * (v_now - v_ref)
    accel = xp.where(stop, -C.LQR_STOPPING_GAIN * (v_now - v_ref), accel_go)

    alpha = accel_go * _DT
    v2, va, a2 = v_now * v_now, v_now * alpha, alpha * alpha
    a01 = _A01[0] * v_now + _A01[1] * alpha
    a02 = _A02[0] * v2 + _A02[1] * va + _A02[2] * a2
    b0 = _B0[0] * v2 + _B0[1] * va + _B0[2] * a2
    b1 = _B1[0] * v_now + _B1[1] * alpha
    g0 = -_DT * _DT * (plan.kappa_v2[k] * v2 + plan.kappa_cross[k] * va + plan.kappa_alpha2[k] * a2)
    g1 = -_DT * (plan.kappa_sum[k] * v_now + plan.kappa_j[k] * alpha)
    z0 = lateral_error + a01 * heading_error + a02 * steering + g0
    z1 = _wrap(xp, heading_error + a01 / _L * steering + g1)
    z2 = _wrap(xp, steering)
    steer_rate = -(_Q0 * b0 * z0 + _Q1 * b1 * z1 + _Q2 * _B2 * z2) / (
        _Q0 * b0 * b0 + _Q1 * b1 * b1 + _STEER_DENOM_CONST
    )
    return accel, xp.where(stop, 0.0, steer_rate)


_ACCEL_LAG = C.BICYCLE_DT_S / (C.BICYCLE_DT_S + C.BICYCLE_ACCEL_TIME_CONSTANT_S)
_STEER_LAG = C.BICYCLE_DT_S / (C.BICYCLE_DT_S + C.BICYCLE_STEERING_TIME_CONSTANT_S)
_TWO_PI = 2.0 * math.pi


def _bicycle_step(xp, x, y, heading, v, accel_prev, steer_prev, yaw_rate_prev, accel_cmd, steer_rate_cmd):
    """One Euler step (0.1 s, as NAVSIM's float :data:`~evalkit.core.constants.BICYCLE_DT_S`) of NAVSIM's kinematic
    bicycle with first-order command lags, on the state's columns (B,) or floats; returns the next values (x, y,
    heading, velocity, acceleration, steering angle, yaw rate, yaw acceleration, steering rate). The heading wraps
    with nuPlan's ``principal_value`` (:func:`evalkit.core.frames.principal_value`)."""
    dt, wheelbase = C.BICYCLE_DT_S, C.EGO_WHEELBASE_M
    accel = _ACCEL_LAG * (accel_cmd - accel_prev) + accel_prev
    steer_ideal = dt * steer_rate_cmd + steer_prev
    steer_lagged = _STEER_LAG * (steer_ideal - steer_prev) + steer_prev
    steer_rate = (steer_lagged - steer_prev) / dt
    x_next = x + v * xp.cos(heading) * dt
    y_next = y + v * xp.sin(heading) * dt
    heading_next = (heading + v * xp.tan(steer_prev) / wheelbase * dt + math.pi) % _TWO_PI - math.pi
    v_next = v + accel * dt
    steer_next = xp.clip(steer_prev + steer_rate * dt, -C.BICYCLE_MAX_STEERING_RAD, C.BICYCLE_MAX_STEERING_RAD)
    yaw_rate = v_next * xp.tan(steer_next) / wheelbase
    return (
        x_next,
        y_next,
        heading_next,
        v_next,
        accel,
        steer_next,
        yaw_rate,
        (yaw_rate - yaw_rate_prev) / dt,
        steer_rate,
    )


_COLUMNS = (
    S.X,
    S.Y,
    S.HEADING,
    S.VELOCITY_X,
    S.ACCELERATION_X,
    S.STEERING_ANGLE,
    S.ANGULAR_VELOCITY,
    S.ANGULAR_ACCELERATION,
    S.STEERING_RATE,
)
"""The state columns the bicycle writes, in :func:`_bicycle_step`'s order (lateral velocity and acceleration are 0)."""


def _rollout(xp, state: tuple, plan: _Schedule) -> list[tuple]:
    """The 40 steps from the first seven :data:`_COLUMNS` values of the initial state; one 9-tuple per step."""
    steps = []
    for k in range(C.NUM_SIM_STEPS):
        x, y, heading, v, accel, steering, yaw_rate = state
        accel_cmd, steer_rate_cmd = _lqr_commands(xp, x, y, heading, v, steering, plan, k)
        step = _bicycle_step(xp, x, y, heading, v, accel, steering, yaw_rate, accel_cmd, steer_rate_cmd)
        steps.append(step)
        state = step[:7]
    return steps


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
    plan = _Schedule(reference, *fit_velocity_and_curvature_profiles(reference))
    states = np.zeros((batch, C.NUM_SIM_STATES, STATE_SIZE))
    states[:, 0] = initial
    if batch <= _SCALAR_MAX_BATCH:
        for b in range(batch):
            steps = _rollout(_Floats, tuple(initial[b, list(_COLUMNS[:7])].tolist()), plan.row(b))
            states[b][1:, _COLUMNS] = np.array(steps)  # (steps, 9)
    else:
        steps = _rollout(_Columns, tuple(initial[:, c].copy() for c in _COLUMNS[:7]), plan)
        states[:, 1:, _COLUMNS] = np.array(steps).transpose(2, 0, 1)  # (steps, 9, B) -> (B, steps, 9)
    return states[0] if squeeze else states


def simulate_plan(
    initial_state: np.ndarray, plan: Trajectory | np.ndarray, interval_s: float | None = None
) -> np.ndarray:
    """Simulate one plan (a :class:`Trajectory`) or a batch of ego-frame poses (B, N, 3) from ``initial_state``.

    Returns (41, 11) for a single plan and (B, 41, 11) for a batch.
    """
    if isinstance(plan, Trajectory):
        poses, interval = plan.poses, plan.interval_s
    else:
        poses = np.asarray(plan, dtype=np.float64)
        interval = C.TRAJECTORY_INTERVAL_S if interval_s is None else interval_s
    state = np.asarray(initial_state, dtype=np.float64)
    reference = interpolate_plan(state[[S.X, S.Y, S.HEADING]], poses, interval)
    return simulate_reference(state, reference)
