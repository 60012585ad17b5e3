"""NAVSIM's agent interface, so a NAVSIM agent ports by changing its imports only.

Replace ``navsim.agents.abstract_agent``, ``navsim.common.dataclasses``,
``navsim.planning.training.abstract_feature_target_builder`` and
``nuplan.planning.simulation.trajectory.trajectory_sampling`` with ``evalkit.navsim_compat``: the classes keep
NAVSIM's names, fields and call shapes (``compute_trajectory(agent_input)`` with one argument,
``Trajectory(poses, trajectory_sampling)``, ``super().__init__(trajectory_sampling)``, ``get_sensor_config()``).
:func:`as_evalkit_agent` (applied by the runner to every agent) turns such an agent into an evalkit one: it
translates evalkit's agent input into NAVSIM's, the sensor config into camera frames, and the returned trajectory
back, refusing one that is not 8 poses at 0.5 s with an error that says so.

Cameras: evalkit's rig has 4 views; they appear as NAVSIM's ``cam_f0`` (front), ``cam_l1`` (left), ``cam_b0``
(back) and ``cam_r1`` (right), each a :class:`Camera` with ``image`` (H, W, 3 uint8) plus evalkit's ray-cast
``points`` / ``valid``; the other NAVSIM cameras and the lidar are None. Leave out of the port what only NAVSIM's
data pipeline has (``Scene`` targets from logs, lidar).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch

from evalkit.agents.base import AgentInput as EvalkitAgentInput
from evalkit.agents.base import SensorConfig as EvalkitSensorConfig
from evalkit.core import constants as C
from evalkit.core.types import Trajectory as EvalkitTrajectory
from evalkit.core.types import TrajectoryError

CAMERA_VIEWS = {"cam_f0": 0, "cam_l1": 1, "cam_b0": 2, "cam_r1": 3}
"""NAVSIM camera name -> view index of evalkit's rig (front, left, back, right)."""
NAVSIM_CAMERAS = ("cam_f0", "cam_l0", "cam_l1", "cam_l2", "cam_r0", "cam_r1", "cam_r2", "cam_b0")
HISTORY_FRAMES = 4
"""NAVSIM's agent input: 4 frames at 2 Hz, iteration 3 is now."""


@dataclass(frozen=True)
class TrajectorySampling:
    """nuPlan's sampling: any two of ``num_poses``, ``time_horizon`` [s] and ``interval_length`` [s]."""

    num_poses: int | None = None
    time_horizon: float | None = None
    interval_length: float | None = None

    def __post_init__(self):
        n, t, dt = self.num_poses, self.time_horizon, self.interval_length
        if sum(v is not None for v in (n, t, dt)) < 2:
            raise ValueError("TrajectorySampling: give two of num_poses, time_horizon, interval_length")
        if n is None:
            object.__setattr__(self, "num_poses", int(round(t / dt)))
        elif dt is None:
            object.__setattr__(self, "interval_length", t / n)
        elif t is None:
            object.__setattr__(self, "time_horizon", n * dt)

    @property
    def step_time(self) -> float:
        return self.interval_length


@dataclass
class Trajectory:
    """NAVSIM's trajectory: (num_poses, 3) poses x [m], y [m], heading [rad] in the ego rear-axle frame."""

    poses: Any
    trajectory_sampling: TrajectorySampling = field(
        default_factory=lambda: TrajectorySampling(time_horizon=4, interval_length=0.5)
    )


@dataclass
class EgoStatus:
    """NAVSIM's ego status; in the agent input its pose is relative to the current frame (``in_global_frame`` False)."""

    ego_pose: np.ndarray
    ego_velocity: np.ndarray
    ego_acceleration: np.ndarray
    driving_command: np.ndarray
    in_global_frame: bool = False


@dataclass
class Camera:
    image: np.ndarray | None = None
    """(H, W, 3) uint8 RGB."""
    points: np.ndarray | None = None
    """evalkit's extra: (H, W, 3) ray-cast points [m] in the ego frame of the frame's pose."""
    valid: np.ndarray | None = None


@dataclass
class Cameras:
    cam_f0: Camera | None = None
    cam_l0: Camera | None = None
    cam_l1: Camera | None = None
    cam_l2: Camera | None = None
    cam_r0: Camera | None = None
    cam_r1: Camera | None = None
    cam_r2: Camera | None = None
    cam_b0: Camera | None = None


@dataclass
class AgentInput:
    """NAVSIM's agent input: 4 ego statuses at 2 Hz (oldest first), the cameras per frame, no lidar."""

    ego_statuses: list[EgoStatus]
    cameras: list[Cameras]
    lidars: list = field(default_factory=list)


@dataclass
class SensorConfig:
    """NAVSIM's sensor config: per sensor True (every history frame), False, or the list of frame indices (0-3)."""

    cam_f0: bool | list[int] = False
    cam_l0: bool | list[int] = False
    cam_l1: bool | list[int] = False
    cam_l2: bool | list[int] = False
    cam_r0: bool | list[int] = False
    cam_r1: bool | list[int] = False
    cam_r2: bool | list[int] = False
    cam_b0: bool | list[int] = False
    lidar_pc: bool | list[int] = False

    def get_sensors_at_iteration(self, iteration: int) -> list[str]:
        return [
            name
            for name, inc in asdict(self).items()
            if (isinstance(inc, bool) and inc) or (isinstance(inc, list) and iteration in inc)
        ]

    @classmethod
    def build_all_sensors(cls, include: bool | list[int] = True) -> SensorConfig:
        return cls(**{name: include for name in (*NAVSIM_CAMERAS, "lidar_pc")})

    @classmethod
    def build_no_sensors(cls) -> SensorConfig:
        return cls.build_all_sensors(include=False)

    def to_evalkit(self) -> EvalkitSensorConfig:
        """evalkit's config: the views of the cameras asked for, and history back to the oldest frame asked for."""
        frames = [k for k in range(HISTORY_FRAMES) if any(c in CAMERA_VIEWS for c in self.get_sensors_at_iteration(k))]
        if not frames:
            return EvalkitSensorConfig.no_sensors()
        names = tuple(c for c in CAMERA_VIEWS if any(c in self.get_sensors_at_iteration(k) for k in frames))
        return EvalkitSensorConfig(cameras=names, history_frames=HISTORY_FRAMES - min(frames))


class AbstractFeatureBuilder(ABC):
    @abstractmethod
    def get_unique_name(self) -> str: ...

    @abstractmethod
    def compute_features(self, agent_input: AgentInput) -> dict[str, torch.Tensor]: ...


class AbstractTargetBuilder(ABC):
    @abstractmethod
    def get_unique_name(self) -> str: ...

    @abstractmethod
    def compute_targets(self, scene) -> dict[str, torch.Tensor]: ...


class AbstractAgent(torch.nn.Module, ABC):
    """NAVSIM's agent base class (a torch module); subclasses written for NAVSIM run unchanged."""

    def __init__(self, trajectory_sampling: TrajectorySampling | None = None, requires_scene: bool = False):
        super().__init__()
        self._trajectory_sampling = trajectory_sampling or TrajectorySampling(time_horizon=4, interval_length=0.5)
        self.requires_scene = requires_scene

    @abstractmethod
    def name(self) -> str: ...

    @abstractmethod
    def get_sensor_config(self) -> SensorConfig: ...

    @abstractmethod
    def initialize(self) -> None: ...

    def forward(self, features: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def get_feature_builders(self) -> list[AbstractFeatureBuilder]:
        raise NotImplementedError("No feature builders. Agent does not support training.")

    def get_target_builders(self) -> list[AbstractTargetBuilder]:
        raise NotImplementedError("No target builders. Agent does not support training.")

    def compute_trajectory(self, agent_input: AgentInput) -> Trajectory:
        """NAVSIM's default: features from the builders, a batch of one, ``forward`` without gradients."""
        self.eval()
        features: dict[str, torch.Tensor] = {}
        for builder in self.get_feature_builders():
            features.update(builder.compute_features(agent_input))
        features = {k: v.unsqueeze(0) for k, v in features.items()}
        with torch.no_grad():
            poses = self.forward(features)["trajectory"].squeeze(0).numpy()
        return Trajectory(poses)


def to_navsim_input(agent_input: EvalkitAgentInput, sensors: SensorConfig | None = None) -> AgentInput:
    """evalkit's agent input in NAVSIM's shape (cameras only where ``sensors`` asks for them)."""
    statuses = [
        EgoStatus(s.pose.copy(), s.velocity.copy(), s.acceleration.copy(), s.driving_command.copy())
        for s in agent_input.ego_statuses
    ]
    frames = list(agent_input.cameras)
    cameras = []
    for k in range(len(statuses)):
        frame = frames[k - len(statuses) + len(frames)] if k >= len(statuses) - len(frames) else None
        wanted = sensors.get_sensors_at_iteration(k) if sensors is not None else []
        cams = Cameras()
        for name, view in CAMERA_VIEWS.items():
            if frame is not None and name in wanted and view < frame.rgb.shape[0]:
                setattr(cams, name, Camera(frame.rgb[view], frame.points[view], frame.valid[view]))
        cameras.append(cams)
    return AgentInput(statuses, cameras)


def to_evalkit_trajectory(trajectory, agent: str) -> EvalkitTrajectory:
    """A NAVSIM trajectory (or bare poses) as evalkit's; the error names the agent and the sampling it gave."""
    if isinstance(trajectory, EvalkitTrajectory):
        return trajectory
    poses, sampling = (
        (trajectory.poses, trajectory.trajectory_sampling) if isinstance(trajectory, Trajectory) else (trajectory, None)
    )
    if sampling is not None and (
        sampling.num_poses != C.TRAJECTORY_NUM_POSES
        or not np.isclose(sampling.interval_length, C.TRAJECTORY_INTERVAL_S)
    ):
        raise TrajectoryError(
            f"{agent}: trajectory sampled as {sampling.num_poses} poses at {sampling.interval_length:g} s; "
            f"evalkit scores {C.TRAJECTORY_NUM_POSES} poses at {C.TRAJECTORY_INTERVAL_S:g} s "
            "(TrajectorySampling(time_horizon=4, interval_length=0.5))"
        )
    if isinstance(poses, torch.Tensor):
        poses = poses.detach().cpu().numpy()
    return EvalkitTrajectory(np.asarray(poses, dtype=np.float64))


class NavsimAgentAdapter:
    """A NAVSIM-shaped agent behind evalkit's agent interface."""

    def __init__(self, agent):
        self.agent = agent
        self.requires_scene = False  # NAVSIM agents plan from the agent input only
        self._sensors = agent.get_sensor_config()
        if not isinstance(self._sensors, SensorConfig):
            raise TypeError(
                f"{type(agent).__name__}.get_sensor_config(): expected an evalkit.navsim_compat.SensorConfig, "
                f"got {type(self._sensors).__name__}"
            )

    def name(self) -> str:
        return self.agent.name()

    def sensor_config(self) -> EvalkitSensorConfig:
        return self._sensors.to_evalkit()

    def initialize(self) -> None:
        self.agent.initialize()

    def compute_trajectory(self, agent_input: EvalkitAgentInput, scene=None) -> EvalkitTrajectory:
        return to_evalkit_trajectory(
            self.agent.compute_trajectory(to_navsim_input(agent_input, self._sensors)), self.agent.name()
        )


def is_navsim_agent(agent) -> bool:
    """NAVSIM's shape: a ``get_sensor_config`` and no evalkit ``sensor_config``, or a subclass of :class:`AbstractAgent`."""
    return isinstance(agent, AbstractAgent) or (
        callable(getattr(agent, "get_sensor_config", None)) and not callable(getattr(agent, "sensor_config", None))
    )


def as_evalkit_agent(agent):
    """``agent`` itself when it has evalkit's interface, else wrapped in :class:`NavsimAgentAdapter`."""
    return NavsimAgentAdapter(agent) if is_navsim_agent(agent) else agent
