"""What the scorer reads about the world: map layers, PDM-Closed's centreline, and the 41 observation frames.

Everything is in the world frame (metres, radians). Build these once per scene with :func:`map_layers` and
:func:`observation_from_traffic`; every sub-metric then reads them without touching the map again.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from evalkit.core import constants as C
from evalkit.core.frames import normalize_angle
from evalkit.core.geometry import point_polyline_distance
from evalkit.core.scene import (
    DRIVABLE_KINDS,
    PACIFICA,
    EgoFootprint,
    PolygonKind,
    SceneMap,
    TrafficLight,
    lane_ring,
)
from evalkit.core.traffic import TrafficFrames
from evalkit.core.types import TrafficLightState
from evalkit.metrics.shapes import RingSet, points_in_ring

CENTERLINE_MAX_LANES = 30


@dataclass(frozen=True)
class MapLayers:
    lane_ids: tuple[str, ...]
    lane_rings: tuple[np.ndarray, ...]
    """Polygons of every LANE and LANE_CONNECTOR (from centreline and width)."""
    lane_on_route: np.ndarray
    drivable_rings: tuple[np.ndarray, ...]
    """ROADBLOCK, INTERSECTION and CARPARK polygons (lane connectors alone are not drivable, §1.6)."""
    intersection_rings: tuple[np.ndarray, ...]
    centerline: np.ndarray
    """PDM-Closed's centreline (P, 2): from the starting lane along successors on the route; never changes lane."""
    centerline_speed_limit_mps: float
    lane_set: RingSet = field(init=False, repr=False)
    """``lane_rings`` indexed for point tests (:class:`~evalkit.metrics.shapes.RingSet`); likewise ``drivable_set`` and
    ``intersection_set``. Built here, once per scene's layers, from the rings the scene's map holds."""
    drivable_set: RingSet = field(init=False, repr=False)
    intersection_set: RingSet = field(init=False, repr=False)

    def __post_init__(self):
        for rings, name in (
            (self.lane_rings, "lane_set"),
            (self.drivable_rings, "drivable_set"),
            (self.intersection_rings, "intersection_set"),
        ):
            object.__setattr__(self, name, RingSet.of(rings))


def _starting_lane(scene_map: SceneMap, rings: dict, rear_axle: np.ndarray, heading: float, center: np.ndarray):
    route = [scene_map.lane(lane_id) for lane_id in scene_map.route_lane_ids]
    if not route:
        route = list(scene_map.lanes)
    if not route:
        raise ValueError("scene map: holds no lane, so there is no starting lane for the scorer's centreline (§1.6)")
    best, best_err = None, np.inf
    for lane in route:
        if points_in_ring(rear_axle[None], rings[lane.id])[0]:
            d = np.diff(lane.centerline, axis=0)
            k = int(np.argmin(np.linalg.norm(lane.centerline[:-1] - rear_axle, axis=1)))
            err = abs(normalize_angle(np.arctan2(d[k, 1], d[k, 0]) - heading))
            if err < best_err:
                best, best_err = lane, err
    if best is not None:
        return best
    for lane in route:
        if points_in_ring(center[None], rings[lane.id])[0]:
            return lane
    return min(route, key=lambda ln: point_polyline_distance(center[None], ln.centerline)[0])


def route_lanes(scene_map: SceneMap, start) -> tuple:
    """From the starting lane along successors (on the route first) through up to 30 more lanes; never changes lane."""
    route = set(scene_map.route_lane_ids)
    lanes, lane, seen = [start], start, {start.id}
    for _ in range(CENTERLINE_MAX_LANES):
        nxt = [s for s in lane.successors if s in route and s not in seen] or [
            s for s in lane.successors if s not in seen
        ]
        if not nxt:
            break
        lane = scene_map.lane(nxt[0])
        seen.add(lane.id)
        lanes.append(lane)
    return tuple(lanes)


def route_centerline(scene_map: SceneMap, start) -> np.ndarray:
    """PDM-Closed's centreline (P, 2) world [m]: the :func:`route_lanes` centrelines joined."""
    lanes = route_lanes(scene_map, start)
    return np.vstack([lanes[0].centerline] + [lane.centerline[1:] for lane in lanes[1:]])


def starting_lane(scene_map: SceneMap, ego_pose: np.ndarray, footprint: EgoFootprint = PACIFICA):
    """The lane an ego box ``footprint`` at rear-axle pose ``ego_pose`` (world x, y, heading) starts in, as the
    scorer picks it."""
    rings = {ln.id: lane_ring(ln) for ln in scene_map.lanes}
    center = ego_pose[:2] + footprint.rear_axle_to_center_m * np.array([np.cos(ego_pose[2]), np.sin(ego_pose[2])])
    return _starting_lane(scene_map, rings, np.asarray(ego_pose[:2], float), float(ego_pose[2]), center)


def map_layers(
    scene_map: SceneMap,
    ego_pose: np.ndarray,
    centerline: np.ndarray | None = None,
    footprint: EgoFootprint = PACIFICA,
) -> MapLayers:
    """Layers for scoring a scene whose ego (box ``footprint``) starts at rear-axle pose ``ego_pose`` (world x, y,
    heading).

    ``centerline`` (P, 2) world [m], when given, is PDM-Closed's centreline as the data has it (e.g. a NAVSIM
    metric cache's); otherwise it is built from the starting lane along its successors on the route (§1.6).
    """
    rings = {ln.id: lane_ring(ln) for ln in scene_map.lanes}
    route = set(scene_map.route_lane_ids)
    center = ego_pose[:2] + footprint.rear_axle_to_center_m * np.array([np.cos(ego_pose[2]), np.sin(ego_pose[2])])
    start = _starting_lane(scene_map, rings, np.asarray(ego_pose[:2], float), float(ego_pose[2]), center)
    if centerline is None:
        line = route_centerline(scene_map, start)
    else:
        line = np.asarray(centerline, dtype=np.float64)
        if line.ndim != 2 or line.shape[0] < 2 or line.shape[1] != 2 or not np.all(np.isfinite(line)):
            raise ValueError(f"centerline: expected a finite (P >= 2, 2) polyline [m, world], got shape {line.shape}")
    drivable_kinds = DRIVABLE_KINDS
    return MapLayers(
        lane_ids=tuple(rings),
        lane_rings=tuple(rings.values()),
        lane_on_route=np.array([lid in route for lid in rings], dtype=bool),
        drivable_rings=tuple(p.ring for p in scene_map.polygons if p.kind in drivable_kinds),
        intersection_rings=tuple(p.ring for p in scene_map.polygons if p.kind == PolygonKind.INTERSECTION),
        centerline=line,
        centerline_speed_limit_mps=float(start.speed_limit_mps),
    )


@dataclass(frozen=True)
class Observation(TrafficFrames):
    """Background objects over the 41 steps (the traffic's frames) and the red-light polygons (§1.5)."""

    red_light_rings: tuple[np.ndarray, ...]
    red_light_active: np.ndarray
    """(num rings, 41): whether each on-route connector polygon is red at each step."""

    @property
    def is_agent(self) -> np.ndarray:
        """nuPlan's ``Agent`` classes (vehicle, pedestrian, bicycle); the others are static objects."""
        return np.array([not t.is_static_kind for t in self.types], dtype=bool)

    def first_seen_speed(self) -> np.ndarray:
        """Speed [m/s] in the first frame each object appears in (NAVSIM reads 'stopped' there, §10.1)."""
        first = np.argmax(self.valid, axis=1)
        return self.speed[np.arange(len(self.ids)), first] if len(self.ids) else np.zeros(0)


def red_light_polygons(lights: tuple[TrafficLight, ...], scene_map: SceneMap, num_states: int = C.NUM_SIM_STATES):
    """Whole on-route connector polygons whose light is RED, per step (2 Hz states held for 5 steps, 10 Hz states
    read step by step)."""
    route = set(scene_map.route_lane_ids)
    rings, active = [], []
    for light in lights:
        red = light.states_at_steps(np.arange(num_states)) == TrafficLightState.RED
        for lane_id in light.lane_ids:
            if lane_id in route and red.any():
                lane = scene_map.lane(lane_id)
                rings.append(lane_ring(lane))
                active.append(red)
    return tuple(rings), np.array(active, dtype=bool).reshape(len(rings), num_states)


def with_red_lights(frames: TrafficFrames, rings: tuple[np.ndarray, ...], active: np.ndarray) -> Observation:
    return Observation(*(getattr(frames, f.name) for f in fields(TrafficFrames)), rings, active)


def observation_from_traffic(
    frames: TrafficFrames, lights: tuple[TrafficLight, ...], scene_map: SceneMap
) -> Observation:
    rings, active = red_light_polygons(lights, scene_map, frames.x.shape[1])
    return with_red_lights(frames, rings, active)
