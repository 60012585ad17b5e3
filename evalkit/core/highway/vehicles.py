"""highway-env vehicles that know about traffic lights, plus scripted pedestrians.

highway-env has no traffic lights (its issues #506, #545). These IDM vehicles treat the stop line of a red (or a
stoppable yellow) connector ahead on their route as a stopped leader, so IDM brings them to rest before it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from highway_env import utils
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle

from evalkit.core.constants import SIM_DT_S
from evalkit.core.types import AgentType, TrafficLightState

if TYPE_CHECKING:
    from evalkit.core.highway.spec import LightSpec, WorldSpec

STOP_LINE_MARGIN_M = 1.0
"""Distance [m] an IDM vehicle keeps between its front bumper and a red stop line."""
COMFORTABLE_STOP_DECEL_MPS2 = 3.5
"""A yellow light is obeyed when stopping needs no more than this deceleration [m/s^2]."""
LIGHT_LOOKAHEAD_M = 80.0
CROSSWALK_LOOKAHEAD_M = 50.0
CROSSWALK_MARGIN_M = 2.0
"""A walker this close to a crosswalk's bounding box [m] counts as crossing."""


class SignalAwareIDM(IDMVehicle):
    """IDM/MOBIL that stops for red lights and stoppable yellows; ``clock`` returns the world time [s]."""

    world: WorldSpec | None = None
    clock = None
    runs_late_amber = False
    speed_schedule: tuple[tuple[float, float], ...] = ()
    forced_lane_change = None

    def act(self, action=None):
        if self.crashed:
            return
        now = self.clock() if self.clock else 0.0
        for t_switch, speed in self.speed_schedule:
            if now >= t_switch:
                self.target_speed = speed
        if self.forced_lane_change is not None and now >= self.forced_lane_change[0]:
            self.target_lane_index = self.forced_lane_change[1]
            self.forced_lane_change = None
            self.enable_lane_change = False
        super().act()
        stop_accel = self._signal_acceleration(now)
        crosswalk_accel = self._crosswalk_acceleration()
        if crosswalk_accel is not None:
            stop_accel = crosswalk_accel if stop_accel is None else min(stop_accel, crosswalk_accel)
        if stop_accel is not None:
            self.action["acceleration"] = float(
                np.clip(min(self.action["acceleration"], stop_accel), -self.ACC_MAX, self.ACC_MAX)
            )
        self._no_reverse()

    def _no_reverse(self) -> None:
        """Brake at most to a standstill within the step: highway-env lets an IDM vehicle's speed go negative (its
        floor is -40 m/s), so a driver stopping behind a queue rolled backwards (gen-5 logged experts reversing
        1.5 m in 4 s in stop-and-go traffic)."""
        if self.action and self.speed >= 0.0:
            self.action["acceleration"] = max(float(self.action["acceleration"]), -self.speed / SIM_DT_S)

    def _upcoming_edges(self):
        """(edge, distance [m] from the vehicle centre to the start of that edge) along the route ahead."""
        lane = self.lane
        s_now = lane.local_coordinates(self.position)[0]
        dist = lane.length - s_now
        edges = []
        route = self.route or []
        current = self.lane_index[:2]
        idx = next((i for i, r in enumerate(route) if r[:2] == current), None)
        if idx is None:
            return edges
        for from_, to_, _ in route[idx + 1 :]:
            if dist > LIGHT_LOOKAHEAD_M:
                break
            edges.append(((from_, to_), dist))
            lanes = self.road.network.graph[from_][to_]
            dist += lanes[0].length
        return edges

    def _signal_acceleration(self, now: float) -> float | None:
        if self.world is None or not self.world.lights:
            return None
        for edge, dist_to_start in self._upcoming_edges():
            light: LightSpec | None = self.world.light_of_edge(edge)
            if light is None:
                continue
            state = light.state(now)
            gap = dist_to_start - self.LENGTH / 2.0 - STOP_LINE_MARGIN_M
            if state == TrafficLightState.GREEN or gap < -0.5:
                continue
            if state == TrafficLightState.YELLOW:
                if self.runs_late_amber:
                    continue
                needed = self.speed**2 / (2.0 * max(gap, 0.1))
                if needed > COMFORTABLE_STOP_DECEL_MPS2:
                    continue
            return self._idm_to_stopped_point(max(gap, 0.05))
        return None

    def _crosswalk_acceleration(self) -> float | None:
        """Yield to pedestrians on (or stepping onto) a crosswalk that the current lane crosses ahead."""
        if self.world is None or not self.world.crosswalks:
            return None
        lane = self.lane
        s_now = lane.local_coordinates(self.position)[0]
        walkers = [v for v in self.road.vehicles if isinstance(v, Pedestrian) and v.speed > 0.0]
        if not walkers:
            return None
        best = None
        for ring in self.world.crosswalks:
            coords = np.array([lane.local_coordinates(p) for p in ring])
            if np.all(np.abs(coords[:, 1]) > lane.width_at(0) / 2 + 4.0):
                continue  # this lane does not cross it
            s_start = float(coords[:, 0].min())
            gap = s_start - s_now - self.LENGTH / 2.0 - STOP_LINE_MARGIN_M
            if gap < -0.5 or gap > CROSSWALK_LOOKAHEAD_M:
                continue
            lo, hi = ring.min(axis=0) - CROSSWALK_MARGIN_M, ring.max(axis=0) + CROSSWALK_MARGIN_M
            if any(np.all((w.position >= lo) & (w.position <= hi)) for w in walkers):
                accel = self._idm_to_stopped_point(max(gap, 0.05))
                best = accel if best is None else min(best, accel)
        return best

    def _idm_to_stopped_point(self, gap_m: float) -> float:
        target = utils.not_zero(self.target_speed)
        v = max(self.speed, 0.0)
        desired = 2.0 + v * self.TIME_WANTED + v * v / (2.0 * np.sqrt(self.COMFORT_ACC_MAX * -self.COMFORT_ACC_MIN))
        return self.COMFORT_ACC_MAX * (1.0 - (v / abs(target)) ** self.DELTA - (desired / gap_m) ** 2)


EXPERT_ACC_MAX_MPS2 = 5.0
EXPERT_COMFORT_ACC_MPS2 = 2.5
EXPERT_JERK_MAX_MPS3 = 10.0


class ExpertVehicle(SignalAwareIDM):
    """The logged ego ("human"): signal-aware IDM/MOBIL with optional corner cutting.

    It drives more smoothly than highway-env's default IDM (acceleration within +-5 m/s^2, changing by at most
    10 m/s^3), as people do; highway-env's own 6 m/s^2 steps would make its 0.5 s log poses hard for NAVSIM's
    tracker to follow, and the human reference would crash in simulation where it did not in the log.
    """

    corner_cut_m = 0.0
    ACC_MAX = EXPERT_ACC_MAX_MPS2
    COMFORT_ACC_MAX = EXPERT_COMFORT_ACC_MPS2
    _last_accel = 0.0

    def act(self, action=None):
        super().act(action)
        if self.crashed or not self.action:
            return
        step = EXPERT_JERK_MAX_MPS3 * 0.1
        accel = float(np.clip(self.action["acceleration"], self._last_accel - step, self._last_accel + step))
        self.action["acceleration"] = accel
        self._no_reverse()  # the jerk limit must not carry a stopping driver backwards
        self._last_accel = float(self.action["acceleration"])

    def steering_control(self, target_lane_index):
        lane = self.road.network.get_lane(target_lane_index)
        s, lat = lane.local_coordinates(self.position)
        lat_target = 0.0
        if self.corner_cut_m and hasattr(lane, "radius"):
            # CircularLane: positive lateral points to the centre when the phase increases ("clockwise").
            lat_target = self.corner_cut_m if lane.direction > 0 else -self.corner_cut_m
        heading_ahead = lane.heading_at(s + self.speed * self.TAU_PURSUIT)
        lateral_speed = -self.KP_LATERAL * (lat - lat_target)
        heading_ref = heading_ahead + np.clip(
            np.arcsin(np.clip(lateral_speed / utils.not_zero(self.speed), -1, 1)), -np.pi / 4, np.pi / 4
        )
        heading_rate = self.KP_HEADING * utils.wrap_to_pi(heading_ref - self.heading)
        slip = np.arcsin(np.clip(self.LENGTH / 2 / utils.not_zero(self.speed) * heading_rate, -1, 1))
        return float(np.clip(np.arctan(2 * np.tan(slip)), -self.MAX_STEERING_ANGLE, self.MAX_STEERING_ANGLE))


class Pedestrian(Vehicle):
    """A walker on a straight line at constant velocity between two times; IDM vehicles see it as a leader."""

    kind = AgentType.PEDESTRIAN

    def __init__(self, road, position, velocity, start_time_s, end_time_s, clock, size_m=(0.7, 0.7)):
        velocity = np.asarray(velocity, dtype=float)
        super().__init__(road, position, heading=float(np.arctan2(velocity[1], velocity[0])), speed=0.0)
        self.LENGTH, self.WIDTH = size_m
        self.walk_velocity = velocity
        self.start_time_s, self.end_time_s = start_time_s, end_time_s
        self.clock = clock
        self.check_collisions = False

    def act(self, action=None):
        pass

    def step(self, dt):
        now = self.clock()
        moving = self.start_time_s <= now < self.end_time_s
        self.speed = float(np.linalg.norm(self.walk_velocity)) if moving else 0.0
        if moving:
            self.position = self.position + self.walk_velocity * dt
        self.on_state_update()
