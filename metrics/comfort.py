"""HC: history comfort (§2.8), EC: two-frame extended comfort (§2.9) and PDMS's comfort C on the simulated states
alone (NAVSIM v1.1), with scipy's Savitzky-Golay filters."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.signal import savgol_filter

from evalkit.core import constants as C
from evalkit.core.types import STATE_SIZE
from evalkit.core.types import StateIndex as S
from evalkit.metrics.result import MetricResult, invalid

DT = C.SIM_DT_S
DECIMALS = 8
MAX_ABS_MAG_JERK = 8.37
MAX_ABS_LAT_ACCEL = 4.89
MAX_LON_ACCEL = 2.40
MIN_LON_ACCEL = -4.05
MAX_ABS_YAW_ACCEL = 1.93
MAX_ABS_LON_JERK = 4.13
MAX_ABS_YAW_RATE = 0.95
EC_MAX_ACCEL = 0.7
EC_MAX_JERK = 0.5
EC_MAX_YAW_RATE = 0.1
EC_MAX_YAW_ACCEL = 0.1
EC_MAX_OFFSET_S = 0.55


@lru_cache(maxsize=64)
def _savgol_operator(n: int, window: int, poly: int, deriv: int) -> np.ndarray:
    """scipy's ``savgol_filter`` (mode "interp") on n samples is a linear map: this (n, n) matrix is scipy's own
    filter applied to the identity, so a series costs one matrix product instead of scipy's edge polynomial fits.
    It agrees with calling scipy directly to within float rounding (about 1e-13, far below the 8-decimal rounding
    the comfort checks apply)."""
    return savgol_filter(
        np.eye(n), polyorder=poly, window_length=min(window, n), deriv=deriv, delta=_time_step(n), axis=0
    ).T


def _time_step(n: int) -> float:
    """The derivative's delta as NAVSIM computes it: the mean step of the time axis ``arange(n) * 0.1`` (which is
    0.1 only up to the last bit)."""
    return float(np.diff(np.arange(n) * DT).mean())


def _savgol(y, window, poly, deriv=0):
    return y @ _savgol_operator(y.shape[-1], window, poly, deriv)


def _smooth(y, window=8, poly=2):
    return np.round(_savgol(y, window, poly), DECIMALS)


def _deriv(y, order=1, window=5, poly=2):
    return _savgol(y, window, poly, order)


def _unwrap(headings):
    adjust = np.zeros_like(headings)
    adjust[..., 1:] = np.cumsum(np.round(np.diff(headings, axis=-1) / (2 * np.pi)), axis=-1)
    return headings - 2 * np.pi * adjust


SHORT_HISTORY_MIN_SAMPLES = 6
"""A past shorter than NAVSIM's 1.5 s still gives HC when it spans two 2 Hz samples (0.5 s, 6 samples at 10 Hz)."""


def history_series(history_pose, history_velocity, history_acceleration) -> np.ndarray | None:
    """The past states NAVSIM prepends (§2.8): the logged states at 2 Hz back from t = 0 (-1.5, -1.0, -0.5, 0 s for
    the full 16-sample past), linearly interpolated at 0.1 s from the earliest of them to t = 0, the last sample
    dropped (14 states for the full past); steering, yaw rate and yaw acceleration 0. A shorter past (P samples at
    10 Hz ending at t = 0) gives the same construction over the 2 Hz samples it holds (NAVSIM has no such case);
    under :data:`SHORT_HISTORY_MIN_SAMPLES` it gives None (no past: HC = 1)."""
    num = len(history_pose)
    if num < SHORT_HISTORY_MIN_SAMPLES:
        return None
    idx = np.arange(num - 1, -1, -5)[::-1]  # 2 Hz samples of the 10 Hz history, ending at t = 0
    knots_t = (idx - (num - 1)) * DT
    values = np.column_stack([history_pose, history_velocity, history_acceleration])[idx]
    values[:, 2] = np.unwrap(values[:, 2])
    t = np.arange(idx[0] - (num - 1), 0) * DT  # -1.5 ... -0.1 for the full past
    t = t[:-1]  # the last sample is dropped: 14 states for the full past
    out = np.zeros((len(t), STATE_SIZE))
    cols = [S.X, S.Y, S.HEADING, S.VELOCITY_X, S.VELOCITY_Y, S.ACCELERATION_X, S.ACCELERATION_Y]
    for j, col in enumerate(cols):
        out[:, col] = np.interp(t, knots_t, values[:, j])
    return out


HC_BOUNDS = {
    "lon_accel": (MIN_LON_ACCEL, MAX_LON_ACCEL),
    "lat_accel": (-MAX_ABS_LAT_ACCEL, MAX_ABS_LAT_ACCEL),
    "jerk": (-MAX_ABS_MAG_JERK, MAX_ABS_MAG_JERK),
    "lon_jerk": (-MAX_ABS_LON_JERK, MAX_ABS_LON_JERK),
    "yaw_accel": (-MAX_ABS_YAW_ACCEL, MAX_ABS_YAW_ACCEL),
    "yaw_rate": (-MAX_ABS_YAW_RATE, MAX_ABS_YAW_RATE),
}
"""HC's strict (min, max) bounds [m/s^2, m/s^3, rad/s^2, rad/s] on each filtered signal."""


def _comfort_signals(states: np.ndarray) -> dict[str, np.ndarray]:
    """The six filtered signals (P, n) HC bounds, each rounded to 8 decimals."""
    d = C.EGO_REAR_AXLE_TO_CENTER_M
    omega, alpha = states[..., S.ANGULAR_VELOCITY], states[..., S.ANGULAR_ACCELERATION]
    ax_center = states[..., S.ACCELERATION_X] + d * omega**2 + d * alpha
    ay_center = states[..., S.ACCELERATION_Y]
    lon = _smooth(ax_center)
    lat = _smooth(ay_center)
    mag = _smooth(np.hypot(states[..., S.ACCELERATION_X], states[..., S.ACCELERATION_Y]))
    jerk = np.round(_deriv(mag, 1, 15, 2), DECIMALS)
    lon_jerk = np.round(_deriv(lon, 1, 15, 2), DECIMALS)
    heading = _unwrap(states[..., S.HEADING])
    yaw_rate = np.round(_deriv(heading, 1, 5, 2), DECIMALS)
    yaw_accel = np.round(_deriv(heading, 2, 5, 3), DECIMALS)
    return {
        "lon_accel": lon,
        "lat_accel": lat,
        "jerk": jerk,
        "lon_jerk": lon_jerk,
        "yaw_accel": yaw_accel,
        "yaw_rate": yaw_rate,
    }


def _comfort_checks(name: str, series: np.ndarray, evidence: dict) -> list[MetricResult]:
    """Per proposal of ``series`` (P, n, 11): 1 when each of the six filtered signals stays within HC_BOUNDS."""
    signals = _comfort_signals(series)
    checks = {
        signal: np.all((v > HC_BOUNDS[signal][0]) & (v < HC_BOUNDS[signal][1]), axis=-1)
        for signal, v in signals.items()
    }
    out = []
    for p in range(series.shape[0]):
        failed = [signal for signal, ok in checks.items() if not ok[p]]
        ev = {"signals": {signal: v[p] for signal, v in signals.items()}, "bounds": dict(HC_BOUNDS), **evidence}
        out.append(MetricResult(name, 0.0 if failed else 1.0, True, None, None, ", ".join(failed), evidence=ev))
    return out


def history_comfort(states: np.ndarray, history: np.ndarray | None) -> list[MetricResult]:
    """HC per proposal on the 14 history states followed by the 41 simulated ones; 1 without a history."""
    if history is None:
        return [MetricResult("hc", 1.0, detail="no history") for _ in range(states.shape[0])]
    series = np.concatenate([np.broadcast_to(history, (states.shape[0],) + history.shape), states], axis=1)
    return _comfort_checks("hc", series, {"history_samples": history.shape[0]})


def simulated_comfort(states: np.ndarray) -> list[MetricResult]:
    """PDMS's comfort C (NAVSIM v1.1 ``_calculate_is_comfortable``): HC's six checks on the 41 simulated states
    (P, 41, 11) alone, no history prepended."""
    return _comfort_checks("c", states, {})


def _ec_features(states: np.ndarray) -> dict[str, np.ndarray]:
    """EC's four features of one (n, 11) series, as NAVSIM's ``extract_features`` computes them: scipy's filter called
    directly, on the time axis ``arange(n) * 0.1`` (its mean step is the derivative's delta), and every feature rounded
    to 8 decimals, the jerk taken from the *rounded* acceleration (§2.9)."""
    n = states.shape[0]
    delta = _time_step(n)
    accel = np.round(
        savgol_filter(
            np.hypot(states[:, S.ACCELERATION_X], states[:, S.ACCELERATION_Y]), window_length=min(8, n), polyorder=2
        ),
        DECIMALS,
    )
    heading = _unwrap(states[:, S.HEADING])
    deriv = lambda y, order, window: np.round(
        savgol_filter(y, window_length=min(window, n), polyorder=2, deriv=order, delta=delta), DECIMALS
    )
    return {
        "accel": accel,
        "jerk": deriv(accel, 1, 15),
        "yaw_rate": deriv(heading, 1, 5),
        "yaw_accel": deriv(heading, 2, 5),
    }


EC_LIMITS = {"accel": EC_MAX_ACCEL, "jerk": EC_MAX_JERK, "yaw_rate": EC_MAX_YAW_RATE, "yaw_accel": EC_MAX_YAW_ACCEL}
"""EC's thresholds on the RMS of each feature's difference [m/s^2, m/s^3, rad/s, rad/s^2]; a value equal to its
limit passes."""


def extended_comfort_rms(current: np.ndarray, previous: np.ndarray, offset_s: float) -> dict[str, float]:
    """RMS over the common window of the difference of each EC feature between two simulated rollouts (41, 11)."""
    o = int(round(offset_s / DT))
    cur, prev = _ec_features(current[: C.NUM_SIM_STATES - o]), _ec_features(previous[o:])
    return {name: float(np.sqrt(np.mean((cur[name] - prev[name]) ** 2))) for name in EC_LIMITS}


def extended_comfort(current: np.ndarray, previous: np.ndarray | None, offset_s: float | None) -> MetricResult:
    """EC of two consecutive plans' simulated states (41, 11): their common 3.5 s compared feature by feature."""
    if previous is None or offset_s is None:
        return invalid("ec", "no previous frame")
    if not 0.0 < offset_s < EC_MAX_OFFSET_S:
        return invalid("ec", f"previous frame {offset_s:.2f} s earlier; expected 0 < offset < {EC_MAX_OFFSET_S} s")
    rms = extended_comfort_rms(current, previous, offset_s)
    failed = [f"{n} rms {r:.3f} > {EC_LIMITS[n]}" for n, r in rms.items() if r > EC_LIMITS[n]]
    samples = C.NUM_SIM_STATES - int(round(offset_s / DT))
    return MetricResult(
        "ec",
        0.0 if failed else 1.0,
        True,
        None,
        None,
        "; ".join(failed) or f"{samples} samples compared",
        evidence={"rms": rms, "limits": dict(EC_LIMITS), "samples": samples},
    )
