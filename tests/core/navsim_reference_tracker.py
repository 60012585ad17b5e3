"""A deliberately plain second implementation of NAVSIM's ego simulation, the oracle for ``evalkit.core.tracker``.

Written from ``docs/spec.md`` §1.3 and a reading of NAVSIM's ``batch_lqr.py``, ``batch_lqr_utils.py``,
``batch_kinematic_bicycle.py`` and ``pdm_simulator.py`` (main @ 0a380a9): one proposal at a time, explicit loops,
matrices built entry by entry, ``np.linalg.pinv`` as NAVSIM calls it. Nothing here is vectorised or clever, so
the production tracker can be rewritten for speed and still be checked against it to 1e-9.

What was checked in NAVSIM's code, beyond the spec's text:
- the velocity fit's penalty matrix is ``_make_banded_difference_matrix`` *as executed*: the -1 band overwrites the
  +1 band, leaving -I with one +1 in the last row (§1.3, corrected);
- the bicycle integrates with nuPlan's ``TimePoint.time_s`` of a 100,000 us step, ``100000 * 1e-6``, one ulp below
  the tracker's 0.1;
- heading and steering errors of the lateral LQR are wrapped with ``arctan2(sin, cos)``, the bicycle's heading with
  nuPlan's ``principal_value`` (to [-pi, pi)).
"""

from __future__ import annotations

import math

import numpy as np

# NAVSIM's defaults, restated from its code rather than imported from evalkit.core.constants, so that a wrong
# production constant is caught too.
DT = 0.1
BICYCLE_DT = 100_000 * 1e-6
WHEELBASE = 3.089
HORIZON = 10
JERK_PENALTY = 1e-4
CURVATURE_RATE_PENALTY = 1e-2
INITIAL_CURVATURE_PENALTY = 1e-10
STOP_SPEED = 0.2
STOP_GAIN = 0.5
Q_LON, R_LON = 10.0, 1.0
Q_LAT, R_LAT = (1.0, 10.0, 0.0), 1.0
MAX_STEER = math.pi / 3
ACCEL_TAU, STEER_TAU = 0.2, 0.05
X, Y, H, VX, VY, AX, AY, STEER, STEER_RATE, OMEGA, ALPHA = range(11)


def wrap(angle: float) -> float:
    return math.atan2(math.sin(angle), math.cos(angle))


def principal_value(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def penalty_matrix(n: int) -> np.ndarray:
    """-I (n x n+1) with a single +1 at (n-1, n): what NAVSIM's banded "difference" matrix really is."""
    r = np.zeros((n, n + 1))
    for i in range(n):
        r[i, i] = -1.0
    r[n - 1, n] = 1.0
    return r


def textbook_difference_matrix(n: int) -> np.ndarray:
    """What the docstring of NAVSIM's matrix promises (and nuPlan uses): rows [.., -1, +1, ..]. Not NAVSIM's."""
    r = np.zeros((n, n + 1))
    for i in range(n):
        r[i, i], r[i, i + 1] = -1.0, 1.0
    return r


def fit_profiles(poses: np.ndarray, penalty=penalty_matrix) -> tuple[np.ndarray, np.ndarray]:
    """Velocity and curvature profiles (M,) of one reference (M + 1, 3)."""
    m = len(poses) - 1
    y = np.zeros(2 * m)
    a = np.zeros((2 * m, m))
    for i in range(m):
        y[2 * i] = poses[i + 1, 0] - poses[i, 0]
        y[2 * i + 1] = poses[i + 1, 1] - poses[i, 1]
        c, s = math.cos(poses[i, 2]), math.sin(poses[i, 2])
        a[2 * i, 0], a[2 * i + 1, 0] = c * DT, s * DT
        for j in range(i):  # the accelerations a_0 .. a_{i-1} have acted by displacement i
            a[2 * i, j + 1], a[2 * i + 1, j + 1] = c * DT**2, s * DT**2
    r = np.zeros((m - 2, m))
    r[:, 1:] = penalty(m - 2)
    x = np.linalg.pinv(a.T @ a + JERK_PENALTY * (r.T @ r)) @ a.T @ y
    velocity = np.zeros(m)
    velocity[0] = x[0]
    for i in range(1, m):
        velocity[i] = velocity[i - 1] + x[i] * DT

    dtheta = np.array([wrap(poses[i + 1, 2] - poses[i, 2]) for i in range(m)])
    k = np.zeros((m, m))
    for i in range(m):
        k[i, 0] = velocity[i] * DT
        for j in range(1, i + 1):
            k[i, j] = velocity[i] * DT**2
    q = CURVATURE_RATE_PENALTY * np.eye(m)
    q[0, 0] = INITIAL_CURVATURE_PENALTY
    x = np.linalg.pinv(k.T @ k + q) @ k.T @ dtheta
    curvature = np.zeros(m)
    curvature[0] = x[0]
    for i in range(1, m):
        curvature[i] = curvature[i - 1] + x[i] * DT
    return velocity, curvature


def lqr(
    state: np.ndarray, reference: np.ndarray, velocity: np.ndarray, curvature: np.ndarray, k: int
) -> tuple[float, float]:
    """(acceleration, steering rate) at step k of one proposal."""
    ref_idx = min(k + HORIZON, len(velocity) - 1)
    v_ref = velocity[ref_idx]
    v = state[VX]
    if v_ref <= STOP_SPEED and v <= STOP_SPEED:
        return -STOP_GAIN * (v - v_ref), 0.0
    b_lon = HORIZON * DT
    accel = -b_lon * Q_LON / (b_lon * Q_LON * b_lon + R_LON) * (v - v_ref)

    kappa = [curvature[min(k + i, ref_idx)] for i in range(HORIZON)]
    ex, ey, th = state[X] - reference[k, 0], state[Y] - reference[k, 1], reference[k, 2]
    x0 = np.array([-ex * math.sin(th) + ey * math.cos(th), wrap(state[H] - th), state[STEER]])
    a_total, b_total, g_total = np.eye(3), np.zeros(3), np.zeros(3)
    for i in range(HORIZON):
        v_i = v + accel * DT * i
        a_i = np.array([[1.0, v_i * DT, 0.0], [0.0, 1.0, v_i * DT / WHEELBASE], [0.0, 0.0, 1.0]])
        a_total = a_i @ a_total
        b_total = a_i @ b_total + np.array([0.0, 0.0, DT])
        g_total = a_i @ g_total + np.array([0.0, -v_i * kappa[i] * DT, 0.0])
    error = a_total @ x0 + g_total
    error[1], error[2] = wrap(error[1]), wrap(error[2])
    q = np.diag(Q_LAT)
    steer_rate = -(b_total @ q @ error) / (b_total @ q @ b_total + R_LAT)
    return accel, float(steer_rate)


def bicycle(state: np.ndarray, accel_cmd: float, steer_rate_cmd: float) -> np.ndarray:
    dt = BICYCLE_DT
    accel = state[AX] + dt / (dt + ACCEL_TAU) * (accel_cmd - state[AX])
    steer_ideal = state[STEER] + dt * steer_rate_cmd
    steer_rate = (dt / (dt + STEER_TAU) * (steer_ideal - state[STEER])) / dt
    out = state.copy()
    out[X] = state[X] + state[VX] * math.cos(state[H]) * dt
    out[Y] = state[Y] + state[VX] * math.sin(state[H]) * dt
    out[H] = principal_value(state[H] + state[VX] * math.tan(state[STEER]) / WHEELBASE * dt)
    out[VX] = state[VX] + accel * dt
    out[VY] = 0.0
    out[AX], out[AY] = accel, 0.0
    out[STEER] = min(max(state[STEER] + steer_rate * dt, -MAX_STEER), MAX_STEER)
    out[OMEGA] = out[VX] * math.tan(out[STEER]) / WHEELBASE
    out[ALPHA] = (out[OMEGA] - state[OMEGA]) / dt
    out[STEER_RATE] = steer_rate
    return out


def simulate(initial_state: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """41 simulated states (41, 11) of one proposal tracking 41 reference poses (41, 3)."""
    velocity, curvature = fit_profiles(reference)
    states = [np.asarray(initial_state, dtype=np.float64).copy()]
    for k in range(len(reference) - 1):
        accel, steer_rate = lqr(states[-1], reference, velocity, curvature, k)
        states.append(bicycle(states[-1], accel, steer_rate))
    return np.array(states)


# --- references of every kind the issue lists --------------------------------------------------------------
KINDS = (
    "straight",
    "accelerating",
    "braking_to_stop",
    "stop_and_go",
    "turn_left",
    "turn_right",
    "clothoid",
    "s_curve",
    "stationary",
    "crossing_pi",
    "noisy",
    "zig_zag",
    "speed_oscillation",
    "inconsistent_heading",
    "offset_start",
    "steering_initial_state",
)


def _drive(speed: np.ndarray, curvature: np.ndarray, start: np.ndarray) -> np.ndarray:
    """Poses (41, 3) driven at speed[k] [m/s] with curvature[k] [1/m], 0.1 s steps, integrated finely."""
    poses = np.zeros((41, 3))
    x, y, h = start
    sub = 10
    for k in range(41):
        poses[k] = x, y, wrap(h)
        if k == 40:
            break
        for _ in range(sub):
            x += speed[k] * math.cos(h) * DT / sub
            y += speed[k] * math.sin(h) * DT / sub
            h += speed[k] * curvature[k] * DT / sub
    return poses


def random_case(rng: np.random.Generator, kind: str) -> tuple[np.ndarray, np.ndarray]:
    """(initial state (11,), reference poses (41, 3)) of one kind; a third of the cases at UTM-sized coordinates."""
    t = np.arange(41) * DT
    utm = rng.random() < 1 / 3
    start = np.array(
        [
            rng.uniform(6.5e5, 6.7e5) if utm else rng.uniform(-200, 200),
            rng.uniform(3.9e6, 4.1e6) if utm else rng.uniform(-200, 200),
            rng.uniform(-math.pi, math.pi),
        ]
    )
    v0 = rng.uniform(2.0, 25.0)
    speed, curv = np.full(41, v0), np.zeros(41)
    if kind == "accelerating":
        speed = rng.uniform(0.0, 8.0) + rng.uniform(0.5, 3.0) * t
    elif kind == "braking_to_stop":
        speed = np.maximum(v0 - rng.uniform(2.0, 6.0) * t, 0.0)
    elif kind == "stop_and_go":
        speed = np.abs(rng.uniform(3.0, 10.0) * np.cos(np.pi * t / rng.uniform(2.5, 4.0)))
    elif kind in ("turn_left", "turn_right"):
        curv[:] = (1 if kind == "turn_left" else -1) * rng.uniform(0.02, 0.2)
        speed = np.full(41, rng.uniform(2.0, 12.0))
    elif kind == "clothoid":
        curv = rng.choice([-1, 1]) * rng.uniform(0.01, 0.06) * t
        speed = np.full(41, rng.uniform(3.0, 12.0))
    elif kind == "stationary":
        speed[:] = 0.0
    elif kind == "crossing_pi":
        start[2] = math.pi - rng.uniform(0.01, 0.2)
        curv[:] = rng.uniform(0.03, 0.1)
        speed = np.full(41, rng.uniform(3.0, 10.0))
    elif kind == "speed_oscillation":
        speed = v0 + rng.uniform(1.0, 0.8 * v0) * np.sin(2 * np.pi * t / rng.uniform(0.8, 3.0))
    elif kind == "offset_start":
        curv[:] = rng.uniform(-0.05, 0.05)
    poses = _drive(speed, curv, start)
    local_left = np.stack([-np.sin(poses[:, 2]), np.cos(poses[:, 2])], axis=-1)
    if kind == "s_curve":
        width = rng.choice([-1, 1]) * rng.uniform(2.5, 4.0)
        shift = width / (1 + np.exp(-(t - rng.uniform(1.0, 3.0)) * rng.uniform(2.0, 5.0)))
        poses[:, :2] += shift[:, None] * local_left
        poses[1:, 2] = np.arctan2(np.diff(poses[:, 1]), np.diff(poses[:, 0]))
    elif kind == "zig_zag":
        poses[:, :2] += (rng.uniform(0.2, 0.8) * np.sign(np.sin(np.pi * t / 0.5 + 0.1)))[:, None] * local_left
    elif kind == "noisy":
        poses += rng.normal(0.0, [0.05, 0.05, 0.02], size=poses.shape)
    elif kind == "inconsistent_heading":
        poses[:, 2] += rng.uniform(-0.6, 0.6) + rng.normal(0.0, 0.1, 41)
    poses[:, 2] = np.arctan2(np.sin(poses[:, 2]), np.cos(poses[:, 2]))

    state = np.zeros(11)
    state[[X, Y, H]] = poses[0]
    state[VX] = max(0.0, speed[0] + rng.normal(0.0, 0.3)) if kind != "stationary" else 0.0
    state[VY], state[AX], state[AY] = rng.normal(0.0, 0.05), rng.normal(0.0, 0.5), rng.normal(0.0, 0.5)
    if kind == "offset_start":
        state[[X, Y]] += rng.uniform(-2.0, 2.0, 2)
        state[H] = wrap(state[H] + rng.uniform(-0.4, 0.4))
    if kind == "steering_initial_state" or rng.random() < 0.25:
        state[STEER], state[STEER_RATE] = rng.uniform(-0.3, 0.3), rng.uniform(-0.5, 0.5)
        state[OMEGA], state[ALPHA] = rng.uniform(-0.4, 0.4), rng.uniform(-1.0, 1.0)
    return state, poses
