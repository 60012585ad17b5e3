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
            raise TrajectoryError(f"trajectory poses: expected a numeric (N, 3) array, got {type(self.poses)!r}") from exc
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
            raise TrajectoryError(f"trajectory interval_s: expected a positive number of seconds, got {self.interval_s}")
        poses.setflags(write=False)
        object.__setattr__(self, "poses", poses)

    @property
    def times_s(self) -> np.ndarray:
        return (np.arange(self.poses.shape[0]) + 1) * self.interval_s
