"""Drive a :class:`WorldSpec` in highway-env at 10 Hz and record everything (still in highway-env's frame)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Obstacle

from evalkit.core.constants import EGO_LENGTH_M, EGO_WIDTH_M, SIM_DT_S
from evalkit.core.highway.fast_road import FastRoad
from evalkit.core.highway.spec import WorldSpec
from evalkit.core.highway.vehicles import ExpertVehicle, Pedestrian, SignalAwareIDM
from evalkit.core.tracks import Tracks
from evalkit.core.types import AgentType

SPAWN_CLEARANCE_M = 10.0


@dataclass(frozen=True)
class WorldLog(Tracks):
    """A recorded world: its objects as :class:`Tracks` (N, T) in highway-env's (y-down) frame, ``valid`` where an
    object is on the road; ego arrays (T,) refer to its box centre."""

    spec: WorldSpec
    times_s: np.ndarray
    ego_x: np.ndarray
    ego_y: np.ndarray
    ego_heading: np.ndarray
    ego_speed: np.ndarray
    ego_accel: np.ndarray
    ego_crashed: np.ndarray
    light_states: np.ndarray
    """(L, T) int TrafficLightState of ``spec.lights``."""


class _Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _make_idm(road: Road, spec, world: WorldSpec, clock: _Clock, cls=SignalAwareIDM):
    vehicle = cls.make_on_lane(road, spec.lane, longitudinal=spec.s_m, speed=spec.speed_mps)
    vehicle.target_speed = spec.target_speed_mps
    vehicle.world, vehicle.clock = world, clock
    vehicle.enable_lane_change = spec.lane_change
    if spec.destination is not None:
        vehicle.plan_route_to(spec.destination)
    return vehicle


def _spawn_vehicle(road: Road, spec, world: WorldSpec, clock: _Clock):
    if spec.stopped:
        lane = road.network.get_lane(spec.lane)
        vehicle = Vehicle(road, lane.position(spec.s_m, 0.0), lane.heading_at(spec.s_m), 0.0)
    else:
        vehicle = _make_idm(road, spec, world, clock)
        vehicle.randomize_behavior()
        vehicle.speed_schedule = spec.speed_schedule
        vehicle.forced_lane_change = spec.forced_lane_change
    vehicle.LENGTH, vehicle.WIDTH = spec.length_m, spec.width_m
    vehicle.diagonal = float(np.hypot(spec.length_m, spec.width_m))
    return vehicle


def _is_free(road: Road, position: np.ndarray) -> bool:
    return all(np.linalg.norm(v.position - position) > SPAWN_CLEARANCE_M for v in road.vehicles)


def _left_network(road: Road, vehicle) -> bool:
    if not vehicle.lane_index:
        return True
    _, to_node, _ = vehicle.lane_index
    if road.network.graph.get(to_node):
        return False
    lane = vehicle.lane
    return lane.local_coordinates(vehicle.position)[0] > lane.length + 2.0


def _place_ego(road, spec: WorldSpec, clock: _Clock) -> ExpertVehicle:
    """The logged expert: an IDM/MOBIL vehicle of the ego's size, on the road first."""
    ex = spec.expert
    ego = _make_idm(road, ex, spec, clock, cls=ExpertVehicle)
    ego.LENGTH, ego.WIDTH = EGO_LENGTH_M, EGO_WIDTH_M
    ego.diagonal = float(np.hypot(EGO_LENGTH_M, EGO_WIDTH_M))
    ego.runs_late_amber, ego.corner_cut_m = ex.runs_late_amber, ex.corner_cut_m
    road.vehicles.append(ego)
    return ego


def _place_fixed_objects(road, spec: WorldSpec, clock: _Clock) -> list[tuple[str, AgentType, object]]:
    """Static obstacles and pedestrians, there from the start (vehicles spawn on their schedule)."""
    objects = []
    for i, st in enumerate(spec.statics):
        obstacle = Obstacle(road, np.asarray(st.position, dtype=float), st.heading)
        obstacle.LENGTH, obstacle.WIDTH = st.length_m, st.width_m
        obstacle.diagonal = float(np.hypot(st.length_m, st.width_m))
        road.objects.append(obstacle)
        objects.append((f"static{i}", st.kind, obstacle))
    for i, ps in enumerate(spec.pedestrians):
        ped = Pedestrian(
            road, np.asarray(ps.start, float), ps.velocity_mps, ps.start_time_s, ps.end_time_s, clock, ps.size_m
        )
        road.vehicles.append(ped)
        objects.append((f"ped{i}", ps.kind, ped))
    return objects


def _spawn_due(road, pending: list, spec: WorldSpec, clock: _Clock, objects: list) -> None:
    """Every vehicle whose spawn time has come; a late spawn whose place is taken is dropped."""
    while pending and pending[0][1].spawn_time_s <= clock.t + 1e-9:
        idx, vs = pending.pop(0)
        lane = road.network.get_lane(vs.lane)
        if vs.spawn_time_s > 0 and not _is_free(road, lane.position(vs.s_m, 0.0)):
            continue
        vehicle = _spawn_vehicle(road, vs, spec, clock)
        road.vehicles.append(vehicle)
        objects.append((f"veh{idx}", AgentType.VEHICLE, vehicle))


class _Recorder:
    """The log being written: per object x, y, heading, speed (NaN before it exists and after it left), the ego's
    x, y, heading, speed, acceleration, crashed, and each light's state, per 0.1 s step (highway-env's frame)."""

    def __init__(self, num_steps: int, num_lights: int):
        self.num_steps = num_steps
        self.objects: dict[str, list] = {}
        self.ego = np.zeros((6, num_steps))
        self.lights = np.zeros((num_lights, num_steps), dtype=np.int8)

    def record(self, k: int, objects: list, removed: set[int], ego, spec: WorldSpec, t_s: float) -> None:
        for name, _, obj in objects:
            rec = self.objects.setdefault(name, [np.full(self.num_steps, np.nan) for _ in range(4)])
            if id(obj) in removed:
                continue
            rec[0][k], rec[1][k] = obj.position
            rec[2][k], rec[3][k] = obj.heading, obj.speed
        self.ego[:, k] = (*ego.position, ego.heading, ego.speed, 0.0, float(ego.crashed))
        for j, light in enumerate(spec.lights):
            self.lights[j, k] = int(light.state(t_s))

    def log(self, spec: WorldSpec, objects: list) -> WorldLog:
        names = [n for n, _, _ in objects]
        arr = np.array([self.objects[n] for n in names]).reshape(len(names), 4, self.num_steps)
        present = np.isfinite(arr[:, 0])
        arr = np.nan_to_num(arr)
        return WorldLog(
            spec=spec,
            times_s=np.arange(self.num_steps) * SIM_DT_S,
            ids=tuple(names),
            types=tuple(t for _, t, _ in objects),
            length_m=np.array([float(o.LENGTH) for _, _, o in objects]),
            width_m=np.array([float(o.WIDTH) for _, _, o in objects]),
            x=arr[:, 0],
            y=arr[:, 1],
            heading=arr[:, 2],
            speed=arr[:, 3],
            valid=present,
            ego_x=self.ego[0],
            ego_y=self.ego[1],
            ego_heading=self.ego[2],
            ego_speed=self.ego[3],
            ego_accel=self.ego[4],
            ego_crashed=self.ego[5].astype(bool),
            light_states=self.lights,
        )


def _advance(road, ego, removed: set[int]) -> float:
    """One 0.1 s step of highway-env; vehicles that left the network are taken off. Returns the ego's commanded
    acceleration [m/s^2] of the step."""
    road.act()
    accel = ego.action.get("acceleration", 0.0) if ego.action else 0.0
    road.step(SIM_DT_S)
    for vehicle in list(road.vehicles):
        if vehicle is not ego and not isinstance(vehicle, Pedestrian) and _left_network(road, vehicle):
            road.vehicles.remove(vehicle)
            removed.add(id(vehicle))
    return accel


def run_world(spec: WorldSpec, duration_s: float, seed: int, road_class: type[Road] | None = None) -> WorldLog:
    """Simulate ``spec`` for ``duration_s`` seconds at 10 Hz with highway-env's IDM/MOBIL; deterministic in ``seed``.
    ``road_class``: None for :class:`FastRoad` (highway-env's decisions, cheaper), or highway-env's own ``Road``."""
    rng = np.random.default_rng(seed)
    road = (road_class or FastRoad)(
        network=spec.network, np_random=rng, record_history=False, neighbour_vehicles_connected_lanes=True
    )
    clock = _Clock()
    ego = _place_ego(road, spec, clock)
    pending = sorted(enumerate(spec.vehicles), key=lambda iv: (iv[1].spawn_time_s, iv[0]))
    objects = _place_fixed_objects(road, spec, clock)
    num_steps = int(round(duration_s / SIM_DT_S)) + 1
    recorder = _Recorder(num_steps, len(spec.lights))
    removed: set[int] = set()
    for k in range(num_steps):
        clock.t = k * SIM_DT_S
        _spawn_due(road, pending, spec, clock, objects)
        recorder.record(k, objects, removed, ego, spec, clock.t)
        if k == num_steps - 1:
            break
        recorder.ego[4, k] = _advance(road, ego, removed)
    recorder.ego[4, -1] = recorder.ego[4, -2]
    return recorder.log(spec, objects)
