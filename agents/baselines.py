"""Built-in agents that bracket every table."""

from __future__ import annotations

import numpy as np

from agents.base import Agent, AgentInput
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory, TrajectoryError


class ConstantVelocityAgent(Agent):
    """NAVSIM's ConstantVelocityAgent: straight ahead at the current speed. Sees only the ego status."""

    def name(self) -> str:
        return "constant-velocity"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        speed = float(np.hypot(*agent_input.current.velocity))
        k = np.arange(1, 9)
        return Trajectory(np.column_stack([k * 0.5 * speed, np.zeros(8), np.zeros(8)]))


class HumanAgent(Agent):
    """The logged expert's future (privileged: it reads the scene). An upper reference, not a planner."""

    requires_scene = True

    def name(self) -> str:
        return "human"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        if scene is None:
            raise TrajectoryError("the human agent needs the scene (requires_scene = True)")
        return Trajectory(scene.ego.future_poses)


class StopAgent(Agent):
    """Stays where it is: every multiplier 1 where nothing hits it, EP near 0."""

    def name(self) -> str:
        return "stop"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        return Trajectory(np.zeros((8, 3)))
