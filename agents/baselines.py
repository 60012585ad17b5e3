"""Built-in agents that bracket every table."""

from __future__ import annotations

import numpy as np

from evalkit.agents.base import Agent, AgentInput
from evalkit.core import constants as C
from evalkit.core.frames import absolute_to_relative_poses, normalize_angle
from evalkit.core.scene import Scene
from evalkit.core.traffic import TrafficInput, log_replay
from evalkit.core.types import StateIndex as S
from evalkit.core.types import TrafficLightState, Trajectory, TrajectoryError

CREEP_SPEED_MPS = 4.0
"""Below this speed, a front bumper over a red light's line is a stop that overshot (:class:`PDMClosedAgent`)."""
RED_HOLD_ZONE_M = 4.0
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

    def planning_scene(self, scene: Scene) -> Scene:
        """The scene as this planner reads it (a flawed variant hides part of it)."""
        return scene

    @staticmethod
    def _crept_over_a_red_line(scene: Scene, agent_input: AgentInput) -> bool:
        """Whether the ego, slow, has its front bumper within :data:`RED_HOLD_ZONE_M` of a red connector's start
        (or past it, its rear axle not yet in): a tracked IDM stop re-planned every 0.5 s overshoots the line by a
        metre, PDM-Closed's stop line is then behind its bumper and it would drive on through the red light; it
        holds instead."""
        from evalkit.agents.planning import light_ahead

        light = light_ahead(scene)
        speed = float(np.hypot(*agent_input.current.velocity))
        return (
            light is not None
            and light.state == TrafficLightState.RED
            and speed < CREEP_SPEED_MPS
            and 0.0 < light.distance_m <= C.EGO_REAR_AXLE_TO_FRONT_M + RED_HOLD_ZONE_M
        )

    def initial_state(self, scene: Scene) -> np.ndarray:
        """NAVSIM's initial state (steering 0) with, when ``steering_from_history``, the steering angle and yaw rate
        the last 0.1 s of the ego's history shows: planned from steering 0 in a curve, its own rollouts drift
        outward off a narrow lane, all 15 proposals then score 0 and the slowest one on the outer offset wins,
        which a closed-loop drive repeats every 0.5 s until the ego crawls off the road."""
        from evalkit.metrics.api import scene_initial_state

        state = scene_initial_state(scene)
        pose, velocity = scene.ego.history_pose, scene.ego.history_velocity
        speed = float(np.hypot(*velocity[-1]))
        if self.steering_from_history and len(pose) >= 2 and speed > MIN_STEERING_SPEED_MPS:
            yaw_rate = float(normalize_angle(pose[-1, 2] - pose[-2, 2])) / C.SIM_DT_S
            state[S.STEERING_ANGLE] = np.arctan(C.EGO_WHEELBASE_M * yaw_rate / speed)
            state[S.ANGULAR_VELOCITY] = yaw_rate
        return state

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        from evalkit.metrics.context import map_layers, observation_from_traffic
        from evalkit.metrics.pdm_closed import pdm_closed

        if scene is None:
            raise TrajectoryError("the pdm-closed agent needs the scene (requires_scene = True)")
        scene = self.planning_scene(scene)
        if self._crept_over_a_red_line(scene, agent_input):
            return Trajectory(np.zeros((C.TRAJECTORY_NUM_POSES, 3)))
        state0 = self.initial_state(scene)
        frames = log_replay(TrafficInput.from_scene(scene), np.repeat(state0[None], C.NUM_SIM_STATES, axis=0))
        obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
        states = pdm_closed(state0, map_layers(scene.map, scene.ego.current_pose), obs).states
        step = int(round(C.TRAJECTORY_INTERVAL_S / C.SIM_DT_S))
        poses = states[step::step, [S.X, S.Y, S.HEADING]][: C.TRAJECTORY_NUM_POSES]
        return Trajectory(absolute_to_relative_poses(scene.ego.current_pose, poses))


# --- deliberately flawed planners (what an agreement study must catch) -------------------------------------------
class IgnoreLightsAgent(PDMClosedAgent):
    """PDM-Closed that does not see traffic lights: it drives through red. A flawed planner for the agreement study
    (``evalkit agreement``): TLC is the one sub-metric it should lose."""

    def name(self) -> str:
        return "ignore-lights"

    def planning_scene(self, scene: Scene) -> Scene:
        import dataclasses

        return dataclasses.replace(scene, traffic_lights=())


class NeverBrakesAgent(Agent):
    """Follows the route's centreline at its current speed whatever is ahead (privileged: it reads the map): it
    keeps its lane through curves and junctions but never slows for a vehicle, a pedestrian or a light. A flawed
    planner for the agreement study."""

    requires_scene = True

    def name(self) -> str:
        return "never-brakes"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        from evalkit.agents.planning import route_ahead

        if scene is None:
            raise TrajectoryError("the never-brakes agent needs the scene (requires_scene = True)")
        speed = float(np.hypot(*agent_input.current.velocity))
        path = route_ahead(scene)
        poses = np.array(
            [path.pose_at(speed * C.TRAJECTORY_INTERVAL_S * (k + 1)) for k in range(C.TRAJECTORY_NUM_POSES)]
        )
        return Trajectory(absolute_to_relative_poses(scene.ego.current_pose, poses))
