"""Small shared types: the 11-value ego state layout, trajectories and the enumerations every package uses."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum, IntEnum

import numpy as np

from evalkit.core.constants import TRAJECTORY_INTERVAL_S, TRAJECTORY_NUM_POSES


class Choice(str, Enum):
    """A string option with a fixed set of values (compares and serialises as its value)."""

    @classmethod
    def parse(cls, value, field: str):
        """``value`` as a member; the error names ``field`` and the allowed values."""
        try:
            return cls(value)
        except ValueError:
            allowed = ", ".join(repr(m.value) for m in cls)
            raise ValueError(f"{field}: expected one of {allowed}, got {value!r}") from None

    def __str__(self) -> str:
        return self.value


class TrafficPolicy(Choice):
    """How the other objects move while the ego's plan is simulated."""

    REACTIVE = "reactive"
    """IDM vehicles on their logged paths react to the simulated ego (navhard's policy)."""
    LOG = "log"
    """Every object replays its log."""


class StateIndex(IntEnum):
    """Columns of a simulated ego state (NAVSIM ``StateIndex``); every value refers to the rear axle.

    Positions in the world frame [m], heading [rad], velocities [m/s] and accelerations [m/s^2] in the ego body
    frame, steering angle [rad], steering rate [rad/s], angular velocity [rad/s], angular acceleration [rad/s^2].
    """

    X = 0
    Y = 1
    HEADING = 2
    VELOCITY_X = 3
    VELOCITY_Y = 4
    ACCELERATION_X = 5
    ACCELERATION_Y = 6
    STEERING_ANGLE = 7
    STEERING_RATE = 8
    ANGULAR_VELOCITY = 9
    ANGULAR_ACCELERATION = 10


STATE_SIZE = len(StateIndex)


class AgentType(str, Enum):
    """Object classes of a scene. The first three are NAVSIM's agent types (NC 0 on an at-fault contact)."""

    VEHICLE = "vehicle"
    PEDESTRIAN = "pedestrian"
    BICYCLE = "bicycle"
    TRAFFIC_CONE = "traffic_cone"
    BARRIER = "barrier"
    CZONE_SIGN = "czone_sign"
    GENERIC_OBJECT = "generic_object"

    @property
    def is_static_kind(self) -> bool:
        return self not in (AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.BICYCLE)


AV2_TYPES = {
    "vehicle": AgentType.VEHICLE,
    "bus": AgentType.VEHICLE,
    "pedestrian": AgentType.PEDESTRIAN,
    "cyclist": AgentType.BICYCLE,
    "motorcyclist": AgentType.BICYCLE,
    "riderless_bicycle": AgentType.BICYCLE,
    "static": AgentType.GENERIC_OBJECT,
    "background": AgentType.GENERIC_OBJECT,
    "construction": AgentType.GENERIC_OBJECT,
    "unknown": AgentType.GENERIC_OBJECT,
}
"""Argoverse 2 Motion Forecasting's ``object_type`` values as evalkit types (a bus drives as a vehicle; riders and
riderless bicycles are bicycles; static, background, construction and unknown objects are generic obstacles)."""


def agent_type(value) -> AgentType:
    """``value`` (an :class:`AgentType`, its value, or an Argoverse 2 ``object_type``) as an :class:`AgentType`."""
    if isinstance(value, AgentType):
        return value
    try:
        return AgentType(value)
    except ValueError:
        if value in AV2_TYPES:
            return AV2_TYPES[value]
    ours = ", ".join(repr(t.value) for t in AgentType)
    raise ValueError(f"object type {value!r}: expected one of {ours}, or an Argoverse 2 type ({', '.join(AV2_TYPES)})")


class DrivingCommand(str, Enum):
    """High-level route command given to the agent; ``one_hot`` follows NAVSIM's (left, straight, right, unknown)."""

    LEFT = "left"
    STRAIGHT = "straight"
    RIGHT = "right"
    UNKNOWN = "unknown"

    @property
    def one_hot(self) -> np.ndarray:
        order = (DrivingCommand.LEFT, DrivingCommand.STRAIGHT, DrivingCommand.RIGHT, DrivingCommand.UNKNOWN)
        vec = np.zeros(4, dtype=np.float64)
        vec[order.index(self)] = 1.0
        return vec


class TrafficLightState(IntEnum):
    """Stored as these integers in scene files."""

    GREEN = 0
    YELLOW = 1
    RED = 2
    UNKNOWN = 3


class TrajectoryError(ValueError):
    """A planned trajectory is malformed (shape, dtype or non-finite values)."""


@dataclass(frozen=True)
class Trajectory:
    """A plan: ``poses`` (N, 3) = (x [m], y [m], heading [rad]) in the **ego rear-axle frame** of the current pose.

    Pose k lies at t = (k + 1) * ``interval_s``; the current pose (t = 0) is not included. NAVSIM's default is
    8 poses at 0.5 s.
    """

    poses: np.ndarray
    interval_s: float = TRAJECTORY_INTERVAL_S
    expected_num_poses: int | None = field(default=TRAJECTORY_NUM_POSES, compare=False)

    def __post_init__(self) -> None:
        try:
            poses = np.asarray(self.poses, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise TrajectoryError(
                f"trajectory poses: expected a numeric (N, 3) array, got {type(self.poses)!r}"
            ) from exc
        if poses.ndim != 2 or poses.shape[1] != 3:
            raise TrajectoryError(f"trajectory poses: expected shape (N, 3) = (x, y, heading), got {poses.shape}")
        if self.expected_num_poses is not None and poses.shape[0] != self.expected_num_poses:
            raise TrajectoryError(
                f"trajectory poses: expected {self.expected_num_poses} poses at {self.interval_s} s, got {poses.shape[0]}"
            )
        if not np.all(np.isfinite(poses)):
            bad = np.argwhere(~np.isfinite(poses))[0]
            raise TrajectoryError(f"trajectory poses: non-finite value at pose {bad[0]}, column {'xyh'[bad[1]]}")
        if not (np.isfinite(self.interval_s) and self.interval_s > 0):
            raise TrajectoryError(
                f"trajectory interval_s: expected a positive number of seconds, got {self.interval_s}"
            )
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)

    @property
    def times_s(self) -> np.ndarray:
        return (np.arange(self.poses.shape[0]) + 1) * self.interval_s


PLAN_MAX_ABS_M = 1.0e3
"""The largest |x| or |y| [m] a plan may hold: 4 s at 250 m/s. Further is garbage, not a plan (and overflows the
tracker's fit)."""
PLAN_MAX_ABS_HEADING_RAD = 1.0e3
"""The largest |heading| [rad] a plan may hold (headings need not be wrapped, but must be a number of turns)."""


def _pose_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def plan_poses(plan) -> np.ndarray:
    """The (8, 3) float64 poses (x [m], y [m], heading [rad], ego rear-axle frame, at 0.5 ... 4.0 s) of whatever a
    planner returned, or :class:`TrajectoryError` saying what was expected.

    Taken: a :class:`Trajectory` of 8 poses at 0.5 s, an object with ``.poses`` (NAVSIM's ``Trajectory``, whose
    ``trajectory_sampling`` is checked where it has one), an array-like of real numbers (numpy, torch on CPU, nested
    lists of numbers). Refused: other pose counts or intervals however declared, booleans, strings, complex or
    object values, non-finite values and coordinates beyond :data:`PLAN_MAX_ABS_M`."""
    expected = f"{TRAJECTORY_NUM_POSES} poses (x, y, heading) at {TRAJECTORY_INTERVAL_S} s"
    if isinstance(plan, Trajectory):
        if plan.interval_s != TRAJECTORY_INTERVAL_S:
            raise TrajectoryError(f"expected {expected}, got a Trajectory at interval_s={plan.interval_s!r}")
        plan = plan.poses
    elif not isinstance(plan, (np.ndarray, list, tuple)) and hasattr(plan, "poses"):
        sampling = getattr(plan, "trajectory_sampling", None)
        for name, want in (("interval_length", TRAJECTORY_INTERVAL_S), ("num_poses", TRAJECTORY_NUM_POSES)):
            got = getattr(sampling, name, want)
            if got != want:
                raise TrajectoryError(f"expected {expected}, got a trajectory whose sampling has {name}={got!r}")
        plan = plan.poses
    if isinstance(plan, (list, tuple)):
        rows = list(plan)
        if not all(isinstance(r, (list, tuple, np.ndarray)) for r in rows):
            raise TrajectoryError(f"expected {expected} as a list of [x, y, heading] lists")
        if not all(_pose_number(v) for r in rows if not isinstance(r, np.ndarray) for v in r):
            raise TrajectoryError(f"expected {expected} of real numbers (not booleans or strings)")
    elif not isinstance(plan, np.ndarray) and not hasattr(plan, "__array__"):
        raise TrajectoryError(f"expected {expected} as an array, got {type(plan).__name__}")
    try:
        poses = np.asarray(plan)
    except Exception as exc:  # ragged lists, tensors on a GPU or with grad: say what came back
        raise TrajectoryError(
            f"expected {expected} as an array, got {type(plan).__name__} ({type(exc).__name__}: {exc})"
        ) from None
    if poses.dtype.kind not in "iuf":
        raise TrajectoryError(f"expected {expected} of real numbers, got dtype {poses.dtype}")
    if poses.shape != (TRAJECTORY_NUM_POSES, 3):
        raise TrajectoryError(f"expected {expected}, shape ({TRAJECTORY_NUM_POSES}, 3), got shape {poses.shape}")
    poses = poses.astype(np.float64)
    if not np.all(np.isfinite(poses)):
        bad = np.argwhere(~np.isfinite(poses))[0]
        raise TrajectoryError(f"non-finite value at pose {bad[0]}, column {'xyh'[bad[1]]}")
    if np.abs(poses[:, :2]).max() > PLAN_MAX_ABS_M or np.abs(poses[:, 2]).max() > PLAN_MAX_ABS_HEADING_RAD:
        raise TrajectoryError(f"a pose beyond {PLAN_MAX_ABS_M:g} m or {PLAN_MAX_ABS_HEADING_RAD:g} rad: not a plan")
    poses.setflags(write=False)
    return poses
