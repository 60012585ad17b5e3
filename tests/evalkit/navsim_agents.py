"""NAVSIM's constant-velocity and ego-status-MLP agents as NAVSIM's repository writes them, with only the imports
changed to ``evalkit.navsim_compat`` (the port a user does), and one line more: the checkpoint is read with
``torch.load(..., weights_only=True)``, which NAVSIM leaves implicit, so loading it can never run code. The test
writes a Lightning-style ``state_dict`` file for it."""

from typing import Any, Dict, List, Optional

import numpy as np
import torch

from evalkit.navsim_compat import (AbstractAgent, AbstractFeatureBuilder, AgentInput, SensorConfig, Trajectory,
                                   TrajectorySampling)


class ConstantVelocityAgent(AbstractAgent):
    """Constant velocity baseline agent."""

    requires_scene = False

    def __init__(self, trajectory_sampling: TrajectorySampling = TrajectorySampling(time_horizon=4, interval_length=0.5)):
        self._trajectory_sampling = trajectory_sampling

    def name(self) -> str:
        return self.__class__.__name__

    def initialize(self) -> None:
        pass

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig.build_no_sensors()

    def compute_trajectory(self, agent_input: AgentInput) -> Trajectory:
        ego_velocity_2d = agent_input.ego_statuses[-1].ego_velocity
        ego_speed = (ego_velocity_2d**2).sum(-1) ** 0.5
        num_poses, dt = self._trajectory_sampling.num_poses, self._trajectory_sampling.interval_length
        poses = np.array([[(time_idx + 1) * dt * ego_speed, 0.0, 0.0] for time_idx in range(num_poses)], dtype=np.float32)
        return Trajectory(poses, self._trajectory_sampling)


class EgoStatusFeatureBuilder(AbstractFeatureBuilder):
    def __init__(self):
        pass

    def get_unique_name(self) -> str:
        return "ego_status_feature"

    def compute_features(self, agent_input: AgentInput) -> Dict[str, torch.Tensor]:
        ego_status = agent_input.ego_statuses[-1]
        velocity = torch.tensor(ego_status.ego_velocity)
        acceleration = torch.tensor(ego_status.ego_acceleration)
        driving_command = torch.tensor(ego_status.driving_command)
        return {"ego_status": torch.cat([velocity, acceleration, driving_command], dim=-1).float()}


class EgoStatusMLPAgent(AbstractAgent):
    def __init__(self, trajectory_sampling: TrajectorySampling, hidden_layer_dim: int, lr: float,
                 checkpoint_path: Optional[str] = None):
        super().__init__(trajectory_sampling)
        self._trajectory_sampling = trajectory_sampling
        self._checkpoint_path = checkpoint_path
        self._lr = lr
        self._mlp = torch.nn.Sequential(
            torch.nn.Linear(8, hidden_layer_dim), torch.nn.ReLU(),
            torch.nn.Linear(hidden_layer_dim, hidden_layer_dim), torch.nn.ReLU(),
            torch.nn.Linear(hidden_layer_dim, hidden_layer_dim), torch.nn.ReLU(),
            torch.nn.Linear(hidden_layer_dim, self._trajectory_sampling.num_poses * 3),
        )

    def name(self) -> str:
        return self.__class__.__name__

    def initialize(self) -> None:
        state_dict: Dict[str, Any] = torch.load(self._checkpoint_path, map_location=torch.device("cpu"), weights_only=True)["state_dict"]
        self.load_state_dict({k.replace("agent.", ""): v for k, v in state_dict.items()})

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig.build_no_sensors()

    def get_feature_builders(self) -> List[AbstractFeatureBuilder]:
        return [EgoStatusFeatureBuilder()]

    def forward(self, features: Dict[str, torch.Tensor]) -> Dict[str, torch.Tensor]:
        poses: torch.Tensor = self._mlp(features["ego_status"])
        return {"trajectory": poses.reshape(-1, self._trajectory_sampling.num_poses, 3)}


class FrontCameraAgent(ConstantVelocityAgent):
    """Asks for the front camera of the last two frames and appends, per call, which cameras it got to ``log`` (a
    JSON-lines file: the planner runs in a process of its own)."""

    def __init__(self, log: str):
        super().__init__()
        self.log = log

    def get_sensor_config(self) -> SensorConfig:
        return SensorConfig(cam_f0=[2, 3])

    def compute_trajectory(self, agent_input: AgentInput) -> Trajectory:
        import json

        seen = [c.cam_f0 is not None and c.cam_f0.image is not None for c in agent_input.cameras]
        with open(self.log, "a") as fh:
            fh.write(json.dumps(seen + [agent_input.cameras[-1].cam_l0 is None]) + "\n")
        return super().compute_trajectory(agent_input)


class TenPoseAgent(ConstantVelocityAgent):
    def __init__(self):
        super().__init__(TrajectorySampling(num_poses=10, interval_length=0.5))
