"""Built-in agents that bracket every table."""

from __future__ import annotations

import numpy as np

from agents.base import Agent, AgentInput
from evalkit.core import constants as C
from evalkit.core.frames import absolute_to_relative_poses, normalize_angle
from evalkit.core.scene import Scene
from evalkit.core.traffic import TrafficInput, log_replay
from evalkit.core.types import StateIndex as S
from evalkit.core.types import Trajectory, TrajectoryError


MIN_STEERING_SPEED_MPS = 0.5
"""Below this speed the history's heading change says nothing about the steering angle."""


class ConstantVelocityAgent(Agent):
    """NAVSIM's ConstantVelocityAgent: straight ahead at the current speed. Sees only the ego status (not
    privileged). Expected band on the curated gen-7 splits: EPDMS about 12 on navtest-mini, 17 on navtest, 9 on
    navhard (it cannot turn or stop, and curation keeps mostly frames it fails)."""

    def name(self) -> str:
        return "constant-velocity"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        speed = float(np.hypot(*agent_input.current.velocity))
        k = np.arange(1, 9)
        return Trajectory(np.column_stack([k * 0.5 * speed, np.zeros(8), np.zeros(8)]))


class HumanAgent(Agent):
    """The logged expert's future (privileged: it reads the scene). An upper reference, not a planner. Expected band
    (gen-7): EPDMS about 92 on navtest-mini and navtest, 54 on navhard (its stage-2 starts are not where it would
    have been)."""

    requires_scene = True

    def name(self) -> str:
        return "human"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        if scene is None:
            raise TrajectoryError("the human agent needs the scene (requires_scene = True)")
        return Trajectory(scene.ego.future_poses)


class StopAgent(Agent):
    """Stays where it is; sees nothing (not privileged). Every multiplier is 1 where nothing hits it and EP is near
    0. Expected band on the curated gen-7 splits: EPDMS about 55 on navtest-mini, 52 on navtest, 22 on navhard:
    above constant velocity, which curation's kept frames fail by design."""

    def name(self) -> str:
        return "stop"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        return Trajectory(np.zeros((8, 3)))


class PDMClosedAgent(Agent):
    """The scorer's PDM-Closed reference as a planner (privileged: it reads the scene's map, lights and the objects'
    states at t = 0, and forecasts them at constant velocity). 15 IDM proposals on the centreline and +-1 m,
    simulated with the LQR tracker and scored without history; the best one is the plan. Expected band: near the
    top of every table (it is EP's normaliser), at or above the human log on NC and DAC."""

    requires_scene = True

    def __init__(self, steering_from_history: bool = True):
        self.steering_from_history = bool(steering_from_history)

    def name(self) -> str:
        return "pdm-closed"

    def initial_state(self, scene: Scene) -> np.ndarray:
        """NAVSIM's initial state (steering 0) with, when ``steering_from_history``, the steering angle and yaw rate
        the last 0.1 s of the ego's history shows: planned from steering 0 in a curve, its own rollouts drift
        outward off a narrow lane, all 15 proposals then score 0 and the slowest one on the outer offset wins,
        which a closed-loop drive repeats every 0.5 s until the ego crawls off the road."""
        from metrics.api import scene_initial_state

        state = scene_initial_state(scene)
        pose, velocity = scene.ego.history_pose, scene.ego.history_velocity
        speed = float(np.hypot(*velocity[-1]))
        if self.steering_from_history and len(pose) >= 2 and speed > MIN_STEERING_SPEED_MPS:
            yaw_rate = float(normalize_angle(pose[-1, 2] - pose[-2, 2])) / C.SIM_DT_S
            state[S.STEERING_ANGLE] = np.arctan(C.EGO_WHEELBASE_M * yaw_rate / speed)
            state[S.ANGULAR_VELOCITY] = yaw_rate
        return state

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        from metrics.context import map_layers, observation_from_traffic
        from metrics.pdm_closed import pdm_closed

        if scene is None:
            raise TrajectoryError("the pdm-closed agent needs the scene (requires_scene = True)")
        state0 = self.initial_state(scene)
        frames = log_replay(TrafficInput.from_scene(scene), np.repeat(state0[None], C.NUM_SIM_STATES, axis=0))
        obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
        states = pdm_closed(state0, map_layers(scene.map, scene.ego.current_pose), obs).states
        step = int(round(C.TRAJECTORY_INTERVAL_S / C.SIM_DT_S))
        poses = states[step::step, [S.X, S.Y, S.HEADING]][: C.TRAJECTORY_NUM_POSES]
        return Trajectory(absolute_to_relative_poses(scene.ego.current_pose, poses))
