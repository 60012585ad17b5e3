"""Built-in agents that bracket every table."""

from __future__ import annotations

import zlib

import numpy as np

from evalkit.agents.base import Agent, AgentInput
from evalkit.core import constants as C
from evalkit.core.frames import absolute_to_relative_poses, normalize_angle
from evalkit.core.scene import Scene
from evalkit.core.traffic import TrafficInput, log_replay
from evalkit.core.types import StateIndex as S
from evalkit.core.types import TrafficLightState, Trajectory, TrajectoryError

BASELINES_VERSION = "baselines-r2"
"""What the built-in planners plan (pinned with their scores, ``tests/golden``): a change that moves a baseline's
plans bumps it and gets a CHANGELOG entry. r2: PDM-Closed plans its chosen IDM proposal, not its tracked states."""
CREEP_SPEED_MPS = 4.0
"""Below this speed, a front bumper over a red light's line is a stop that overshot (:class:`PDMClosedAgent`)."""
RED_HOLD_ZONE_M = 4.0
MIN_STEERING_SPEED_MPS = 0.5
"""Below this speed the history's heading change says nothing about the steering angle."""


def _number(name: str, value, low: float = -np.inf, high: float = np.inf) -> float:
    """``value`` as a float within [low, high], or a ValueError naming the parameter."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a number, got {value!r}") from None
    if not (np.isfinite(x) and low <= x <= high):
        raise ValueError(f"{name}: expected a number in [{low:g}, {high:g}], got {value!r}")
    return x


def _numbers(name: str, value) -> tuple[float, ...]:
    """A list of numbers from a list or a comma-separated string (``speed_fractions=0.2,0.6,1.0`` on the CLI)."""
    items = value.split(",") if isinstance(value, str) else value
    try:
        return tuple(_number(name, v) for v in items)
    except TypeError:
        raise ValueError(f"{name}: expected a list of numbers, got {value!r}") from None


class ConstantVelocityAgent(Agent):
    """NAVSIM's ConstantVelocityAgent: straight ahead at the current speed. Sees only the ego status (not
    privileged). Expected band on the curated gen-7 splits: EPDMS about 12 on navtest-mini, 17 on navtest, 9 on
    navhard (it cannot turn or stop, and curation keeps mostly frames it fails). ``speed_scale``: a variant that
    plans at that multiple of the current speed (a planner population's simple members; 1 is NAVSIM's)."""

    def __init__(self, speed_scale: float = 1.0):
        self.speed_scale = _number("speed_scale", speed_scale, 0.0, 10.0)

    def name(self) -> str:
        return "constant-velocity"

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        speed = float(np.hypot(*agent_input.current.velocity)) * self.speed_scale
        k = np.arange(1, 9)
        return Trajectory(np.column_stack([k * 0.5 * speed, np.zeros(8), np.zeros(8)]))


class HumanAgent(Agent):
    """The logged expert's future (privileged: it reads the scene). An upper reference, not a planner. Expected band
    (gen-7): EPDMS about 92 on navtest-mini and navtest, 54 on navhard (its stage-2 starts are not where it would
    have been).

    Perturbed humans (a planner population's members that drive like the log, only worse), all in the ego frame of
    t = 0 and off by default: ``lateral_offset_m`` shifts every pose left (negative: right); ``lateral_noise_m`` adds
    Gaussian lateral noise of that standard deviation to each pose, seeded by ``seed`` and the scene's token (the
    same plan for the same scene whatever the worker); ``brake_delay_s`` (a multiple of 0.5 s) keeps the current
    speed that long before the logged speed profile starts, along the logged path (a driver who reacts late, to a
    braking leader as to anything else); ``speed_scale`` stretches the logged progress along the path."""

    requires_scene = True

    def __init__(
        self,
        lateral_offset_m: float = 0.0,
        lateral_noise_m: float = 0.0,
        brake_delay_s: float = 0.0,
        speed_scale: float = 1.0,
        seed: int = 0,
    ):
        self.lateral_offset_m = _number("lateral_offset_m", lateral_offset_m, -10.0, 10.0)
        self.lateral_noise_m = _number("lateral_noise_m", lateral_noise_m, 0.0, 10.0)
        self.brake_delay_s = _number("brake_delay_s", brake_delay_s, 0.0, C.TRAJECTORY_NUM_POSES * 0.5)
        if (
            abs(self.brake_delay_s / C.TRAJECTORY_INTERVAL_S - round(self.brake_delay_s / C.TRAJECTORY_INTERVAL_S))
            > 1e-9
        ):
            raise ValueError(
                f"brake_delay_s: expected a multiple of {C.TRAJECTORY_INTERVAL_S} s, got {brake_delay_s!r}"
            )
        self.speed_scale = _number("speed_scale", speed_scale, 0.0, 10.0)
        self.seed = int(seed)

    def name(self) -> str:
        return "human"

    @property
    def perturbed(self) -> bool:
        return (self.lateral_offset_m, self.lateral_noise_m, self.brake_delay_s, self.speed_scale) != (0, 0, 0, 1)

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        if scene is None:
            raise TrajectoryError("the human agent needs the scene (requires_scene = True)")
        if not self.perturbed:
            return Trajectory(scene.ego.future_poses)
        speed = float(np.hypot(*agent_input.current.velocity))
        return Trajectory(self._perturbed(np.asarray(scene.ego.future_poses, dtype=np.float64), scene.token, speed))

    def _perturbed(self, future: np.ndarray, token: str, speed_mps: float) -> np.ndarray:
        dt, n = C.TRAJECTORY_INTERVAL_S, C.TRAJECTORY_NUM_POSES
        path = np.vstack([np.zeros(3), future])  # t = 0 (the ego itself) then the 8 logged poses
        seg = np.hypot(*np.diff(path[:, :2], axis=0).T)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        delay = int(round(self.brake_delay_s / dt))
        step = np.concatenate([np.full(delay, speed_mps * dt), seg[: n - delay]]) * self.speed_scale
        s = np.cumsum(step)
        x, y, heading = self._along(path, cum, s)
        rng = np.random.default_rng([self.seed, zlib.crc32(token.encode())])
        lateral = self.lateral_offset_m + (rng.normal(0.0, self.lateral_noise_m, n) if self.lateral_noise_m else 0.0)
        x, y = x - np.sin(heading) * lateral, y + np.cos(heading) * lateral
        return np.column_stack([x, y, heading])

    @staticmethod
    def _along(path: np.ndarray, cum: np.ndarray, s: np.ndarray):
        """Poses at arc lengths ``s`` along the polyline ``path`` (straight on past its end, along its last pose)."""
        if cum[-1] <= 1e-6:  # a log that stands still: stay where it is
            return np.zeros(len(s)), np.zeros(len(s)), np.zeros(len(s))
        keep = np.concatenate([[True], np.diff(cum) > 1e-9])
        p, c = path[keep], cum[keep]
        inside = np.minimum(s, c[-1])
        x, y = np.interp(inside, c, p[:, 0]), np.interp(inside, c, p[:, 1])
        idx = np.clip(np.searchsorted(c, inside, side="right"), 1, len(c) - 1)
        heading = p[idx, 2]
        beyond = np.maximum(s - c[-1], 0.0)
        last = p[-1, 2]
        return x + beyond * np.cos(last), y + beyond * np.sin(last), heading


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
    simulated with the LQR tracker and scored without history; the best one's IDM poses are the plan. Expected band:
    near the top of every table (it is EP's normaliser), at or above the human log on NC and DAC."""

    requires_scene = True

    def __init__(self, steering_from_history: bool = True, **pdm):
        """``pdm``: :class:`~evalkit.metrics.pdm_closed.PDMParams` fields for a variant (``speed_fractions``,
        ``lateral_offsets_m``, ``idm_headway_s``...; lists also as comma-separated text). The scorer's own reference
        never sees them: it is NAVSIM's PDM-Closed whatever the agent is."""
        from evalkit.metrics.pdm_closed import PDMParams

        self.steering_from_history = bool(steering_from_history)
        for name in ("speed_fractions", "lateral_offsets_m"):
            if name in pdm:
                pdm[name] = _numbers(name, pdm[name])
        self.params = PDMParams(**pdm)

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
        chosen = pdm_closed(state0, map_layers(scene.map, scene.ego.current_pose), obs, self.params)
        # the plan is the chosen IDM proposal, as NAVSIM's PDM-Closed returns it (its generator's trajectory), not
        # the proposal's tracked states: the scorer or the drive tracks a plan once more, so a tracked plan lagged
        # twice behind a hard stop (an IDM stop in 1.85 m, tracked once 3.21 m, into a car stopped 2.95 m ahead)
        step = int(round(C.TRAJECTORY_INTERVAL_S / C.SIM_DT_S))
        poses = chosen.proposals[chosen.index][step::step][: C.TRAJECTORY_NUM_POSES]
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
