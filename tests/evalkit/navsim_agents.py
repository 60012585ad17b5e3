"""Planners written against NAVSIM's agent interface, as a NAVSIM user writes one, importing only
``evalkit.navsim_compat`` (the port a user does). Written here, not taken from NAVSIM: each exercises one point of
the interface the port must honour (a one-argument ``compute_trajectory``, a ``TrajectorySampling``, a
``SensorConfig`` per camera and history index, a feature builder feeding ``forward``, a Lightning-style checkpoint
whose keys carry the ``agent.`` prefix)."""

import json

import numpy as np
import torch

from evalkit.navsim_compat import (
    AbstractAgent,
    AbstractFeatureBuilder,
    AgentInput,
    SensorConfig,
    Trajectory,
    TrajectorySampling,
)

FOUR_SECONDS = TrajectorySampling(time_horizon=4, interval_length=0.5)


class HoldSpeedPlanner(AbstractAgent):
    """Keeps the current speed straight ahead: the plan constant velocity makes, reached through NAVSIM's fields
    (``ego_statuses[-1].ego_velocity`` in the ego frame, the sampling's pose count and spacing)."""

    requires_scene = False

    def __init__(self, trajectory_sampling: TrajectorySampling = FOUR_SECONDS):
        super().__init__(trajectory_sampling)

    def name(self) -> str:
        return "HoldSpeedPlanner"

    def initialize(self) -> None:
        """Nothing to load."""

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig.build_no_sensors()

    def compute_trajectory(self, agent_input: AgentInput) -> Trajectory:
        speed_mps = float(np.hypot(*agent_input.ego_statuses[-1].ego_velocity))
        sampling = self._trajectory_sampling
        times_s = sampling.interval_length * np.arange(1, sampling.num_poses + 1)
        poses = np.zeros((sampling.num_poses, 3), dtype=np.float32)  # NAVSIM's planners return float32 poses
        poses[:, 0] = speed_mps * times_s
        return Trajectory(poses, sampling)


class StatusFeatures(AbstractFeatureBuilder):
    """The current ego status as one vector: velocity (2), acceleration (2), the one-hot driving command (4)."""

    def get_unique_name(self) -> str:
        return "status_vector"

    def compute_features(self, agent_input: AgentInput) -> dict[str, torch.Tensor]:
        now = agent_input.ego_statuses[-1]
        parts = [np.asarray(now.ego_velocity), np.asarray(now.ego_acceleration), np.asarray(now.driving_command)]
        return {"status_vector": torch.from_numpy(np.concatenate(parts).astype(np.float32))}


class StatusRegressor(AbstractAgent):
    """A learned planner in NAVSIM's shape: a torch module whose feature builder feeds ``forward`` and whose weights
    come from a Lightning checkpoint (``{"state_dict": {"agent.<name>": tensor}}``) read with ``weights_only``, so
    loading a file can never run code."""

    def __init__(self, trajectory_sampling: TrajectorySampling, hidden: int, checkpoint_path: str | None = None):
        super().__init__(trajectory_sampling)
        self._checkpoint_path = checkpoint_path
        self.encoder = torch.nn.Sequential(torch.nn.Linear(8, hidden), torch.nn.Tanh())
        self.head = torch.nn.Linear(hidden, trajectory_sampling.num_poses * 3)

    def name(self) -> str:
        return "StatusRegressor"

    def initialize(self) -> None:
        checkpoint = torch.load(self._checkpoint_path, map_location="cpu", weights_only=True)
        prefix = "agent."
        self.load_state_dict({k[len(prefix) :]: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefix)})

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig.build_no_sensors()

    def get_feature_builders(self) -> list[AbstractFeatureBuilder]:
        return [StatusFeatures()]

    def forward(self, features: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        flat = self.head(self.encoder(features["status_vector"]))
        return {"trajectory": flat.reshape(-1, self._trajectory_sampling.num_poses, 3)}


class FrontCameraLogger(HoldSpeedPlanner):
    """Asks for the front camera at history indices 2 and 3 (the last two frames) and appends, per call, which
    cameras it received to ``log`` (JSON lines: the planner runs in a process of its own)."""

    def __init__(self, log: str):
        super().__init__()
        self.log = log

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig(cam_f0=[2, 3])

    def compute_trajectory(self, agent_input: AgentInput) -> Trajectory:
        front = [frame.cam_f0 is not None and frame.cam_f0.image is not None for frame in agent_input.cameras]
        with open(self.log, "a") as fh:
            fh.write(json.dumps([*front, agent_input.cameras[-1].cam_l0 is None]) + "\n")
        return super().compute_trajectory(agent_input)


class TenPosePlanner(HoldSpeedPlanner):
    """Plans 5 s (10 poses at 0.5 s), which evalkit must refuse with the reason."""

    def __init__(self):
        super().__init__(TrajectorySampling(num_poses=10, interval_length=0.5))
