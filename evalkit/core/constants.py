"""Every numeric constant of the world simulation, in one place.

Units: metres, seconds, radians. Values follow NAVSIM v2 (``docs/spec.md`` §1) and nuPlan's
``get_pacifica_parameters``; change one only together with the metric-definition version.
"""

from __future__ import annotations

import math

# --- time base -----------------------------------------------------------------------------------
SIM_DT_S = 0.1
"""Simulation and log step [s] (10 Hz)."""
BICYCLE_DT_S = 100_000 * 1e-6
"""The step [s] NAVSIM's bicycle model integrates with: nuPlan's ``TimePoint.time_s`` of a 100,000 us difference,
``time_us * 1e-6``, which is 0.09999999999999999, one ulp below the 0.1 its tracker uses. Kept so the rollout
equals NAVSIM's to the last bit."""
NUM_SIM_STEPS = 40
"""Steps simulated after t = 0; the rollout holds NUM_SIM_STEPS + 1 = 41 states."""
NUM_SIM_STATES = NUM_SIM_STEPS + 1
TRAJECTORY_NUM_POSES = 8
"""Poses an agent outputs (t = 0.5 ... 4.0 s, the current pose excluded)."""
TRAJECTORY_INTERVAL_S = 0.5
HISTORY_NUM_STEPS = 15
"""Ego history samples before t = 0 at 10 Hz (-1.5 ... -0.1 s); with t = 0 that is 16 samples."""
TRAFFIC_LIGHT_DT_S = 0.5
"""Traffic-light states are logged at 2 Hz, as in NAVSIM."""

# --- ego vehicle (nuPlan Chrysler Pacifica) -------------------------------------------------------
EGO_WIDTH_M = 2.297
EGO_LENGTH_M = 5.176
EGO_REAR_AXLE_TO_FRONT_M = 4.049
EGO_REAR_AXLE_TO_REAR_M = 1.127
EGO_WHEELBASE_M = 3.089
EGO_REAR_AXLE_TO_CENTER_M = EGO_LENGTH_M / 2.0 - EGO_REAR_AXLE_TO_REAR_M  # 1.461 m
EGO_HALF_WIDTH_M = EGO_WIDTH_M / 2.0
EGO_HALF_LENGTH_M = EGO_LENGTH_M / 2.0

# --- LQR tracker (NAVSIM BatchLQRTracker defaults) -------------------------------------------------
LQR_Q_LONGITUDINAL = 10.0
LQR_R_LONGITUDINAL = 1.0
LQR_Q_LATERAL = (1.0, 10.0, 0.0)
"""Weights on (lateral error, heading error, steering angle)."""
LQR_R_LATERAL = 1.0
LQR_TRACKING_HORIZON = 10
"""Look-ahead steps of both LQR sub-problems (1.0 s)."""
LQR_JERK_PENALTY = 1e-4
LQR_CURVATURE_RATE_PENALTY = 1e-2
LQR_INITIAL_CURVATURE_PENALTY = 1e-10
LQR_STOPPING_GAIN = 0.5
LQR_STOPPING_VELOCITY_MPS = 0.2

# --- kinematic bicycle (NAVSIM BatchKinematicBicycleModel defaults) -------------------------------
BICYCLE_MAX_STEERING_RAD = math.pi / 3.0
BICYCLE_ACCEL_TIME_CONSTANT_S = 0.2
BICYCLE_STEERING_TIME_CONSTANT_S = 0.05

# --- reactive traffic (NAVSIM navsim_IDM_traffic_agents.yaml) -------------------------------------
IDM_TARGET_VELOCITY_MPS = 10.0
"""Fallback desired speed; a lane's speed limit takes precedence (nuPlan IDMAgent)."""
IDM_MIN_GAP_M = 1.0
IDM_HEADWAY_S = 1.5
IDM_ACCEL_MAX_MPS2 = 1.0
IDM_DECEL_MAX_MPS2 = 2.0
IDM_EXPONENT = 4.0
IDM_RADIUS_M = 100.0

# --- scene extent -------------------------------------------------------------------------------
SCENE_RADIUS_M = 100.0
"""Map elements and agents further than this from the ego at t = 0 are not stored (NAVSIM: 100 m)."""
