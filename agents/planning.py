"""What a privileged planner (``requires_scene = True``) asks of a scene, answered once and tested: the ego's lane,
the route ahead as one path, the vehicle leading on it, and the traffic light ahead.

Everything is at the scene's t = 0 in the world frame (metres, radians); distances are arclengths [m] along the
path from the ego's rear axle. The ego's lane is the scorer's choice (the same lane PDM-Closed starts from: the
on-route lane containing the rear axle that best matches the heading), so a planner and EP agree on where it is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import interpolate_polyline, polyline_arclength, project_to_polyline
from evalkit.core.scene import AGENT_T0_INDEX, Lane, Scene
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.metrics.context import route_centerline, route_lanes, starting_lane

PATH_HALF_WIDTH_M = 1.6
"""An object whose box centre is within this (plus half its width) of the path is on it."""


@dataclass(frozen=True)
class RoutePath:
    """The lanes from the ego's lane along route successors, and their centrelines as one polyline."""

    lanes: tuple[Lane, ...]
    points: np.ndarray
    """(P, 2) world [m]."""
    s_m: np.ndarray
    """(P,) arclength [m] of each point from the path's start."""
    ego_s_m: float
    """Arclength [m] of the ego's rear axle projected onto the path."""

    def ahead(self, s_m: float) -> float:
        """Distance [m] ahead of the ego of a point at arclength ``s_m``."""
        return float(s_m - self.ego_s_m)

    def pose_at(self, distance_m: float) -> np.ndarray:
        """(x, y, heading) world of the point ``distance_m`` ahead of the ego along the path (clamped to its end)."""
        s = float(np.clip(self.ego_s_m + distance_m, 0.0, self.s_m[-1]))
        xy, heading = interpolate_polyline(self.points, np.array([s]))
        return np.array([xy[0, 0], xy[0, 1], heading[0]])


@dataclass(frozen=True)
class Lead:
    """The nearest object on the path ahead: its id and type, the bumper-to-bumper gap [m] and its speed [m/s]."""

    object_id: str
    type: AgentType
    gap_m: float
    speed_mps: float


@dataclass(frozen=True)
class LightAhead:
    """The first light governing a lane of the path ahead: the distance [m] to that lane's start and its state now."""

    light_id: str
    lane_id: str
    distance_m: float
    state: TrafficLightState


def ego_lane(scene: Scene) -> Lane:
    """The lane the ego is in at t = 0 (the scorer's starting lane)."""
    return starting_lane(scene.map, scene.ego.current_pose)


def route_ahead(scene: Scene) -> RoutePath:
    """The route from the ego's lane along successors (on-route ones first), never changing lane, as PDM-Closed
    follows it."""
    start = ego_lane(scene)
    points = route_centerline(scene.map, start)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(points, axis=0), axis=1) > 1e-6])
    points = points[keep]
    s = polyline_arclength(points)
    ego_s, _ = project_to_polyline(np.asarray(scene.ego.current_pose[None, :2], float), points)
    return RoutePath(route_lanes(scene.map, start), points, s, float(ego_s[0]))


def lead_vehicle(scene: Scene, path: RoutePath | None = None, max_distance_m: float = 80.0) -> Lead | None:
    """The nearest object (not a static obstacle behind the ego) whose box centre is on ``path`` ahead of the ego
    within ``max_distance_m``; the gap is from the ego's front bumper to the object's rear (half its length)."""
    path = path or route_ahead(scene)
    agents, t0 = scene.agents, AGENT_T0_INDEX
    best = None
    for k in range(agents.num_agents):
        if not agents.valid[k, t0]:
            continue
        p = np.array([[agents.x[k, t0], agents.y[k, t0]]])
        s, lateral = project_to_polyline(p, path.points)
        ahead = path.ahead(float(s[0]))
        if abs(float(lateral[0])) > PATH_HALF_WIDTH_M + agents.width_m[k] / 2 or not 0.0 < ahead <= max_distance_m:
            continue
        gap = ahead - agents.length_m[k] / 2 - (C.EGO_REAR_AXLE_TO_CENTER_M + C.EGO_LENGTH_M / 2)
        if best is None or gap < best.gap_m:
            best = Lead(agents.ids[k], agents.types[k], float(gap), float(agents.speed[k, t0]))
    return best


def light_ahead(scene: Scene, path: RoutePath | None = None) -> LightAhead | None:
    """The first traffic light governing a lane of ``path`` that starts ahead of the ego (or the ego's own lane),
    with its state at t = 0."""
    path = path or route_ahead(scene)
    starts = {}
    offset = 0.0
    for lane in path.lanes:
        starts[lane.id] = offset
        offset += float(polyline_arclength(lane.centerline)[-1])
    best = None
    for light in scene.traffic_lights:
        for lane_id in light.lane_ids:
            if lane_id not in starts:
                continue
            distance = max(path.ahead(starts[lane_id]), 0.0)
            if best is None or distance < best.distance_m:
                best = LightAhead(light.id, lane_id, distance, light.state_at_step(0))
    return best
