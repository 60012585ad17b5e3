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


def run_world(spec: WorldSpec, duration_s: float, seed: int, road_class: type[Road] | None = None) -> WorldLog:
    """Simulate ``spec`` for ``duration_s`` seconds at 10 Hz with highway-env's IDM/MOBIL; deterministic in ``seed``.
    ``road_class``: None for :class:`FastRoad` (highway-env's decisions, cheaper), or highway-env's own ``Road``."""
    rng = np.random.default_rng(seed)
    road = (road_class or FastRoad)(network=spec.network, np_random=rng, record_history=False, neighbour_vehicles_connected_lanes=True)
    clock = _Clock()

    ex = spec.expert
    ego = _make_idm(road, ex, spec, clock, cls=ExpertVehicle)
    ego.LENGTH, ego.WIDTH = EGO_LENGTH_M, EGO_WIDTH_M
    ego.diagonal = float(np.hypot(EGO_LENGTH_M, EGO_WIDTH_M))
    ego.runs_late_amber, ego.corner_cut_m = ex.runs_late_amber, ex.corner_cut_m
    road.vehicles.append(ego)

    objects: list[tuple[str, AgentType, object]] = []
    pending = sorted(enumerate(spec.vehicles), key=lambda iv: (iv[1].spawn_time_s, iv[0]))
    for i, st in enumerate(spec.statics):
        obstacle = Obstacle(road, np.asarray(st.position, dtype=float), st.heading)
        obstacle.LENGTH, obstacle.WIDTH = st.length_m, st.width_m
        obstacle.diagonal = float(np.hypot(st.length_m, st.width_m))
        road.objects.append(obstacle)
        objects.append((f"static{i}", st.kind, obstacle))
    for i, ps in enumerate(spec.pedestrians):
        ped = Pedestrian(road, np.asarray(ps.start, float), ps.velocity_mps, ps.start_time_s, ps.end_time_s, clock, ps.size_m)
        road.vehicles.append(ped)
        objects.append((f"ped{i}", ps.kind, ped))

    num_steps = int(round(duration_s / SIM_DT_S)) + 1
    vehicle_ids = {}
    records: dict[str, list] = {}
    ego_rec = np.zeros((6, num_steps))
    lights = np.zeros((len(spec.lights), num_steps), dtype=np.int8)
    removed: set[int] = set()

    for k in range(num_steps):
        clock.t = k * SIM_DT_S
        while pending and pending[0][1].spawn_time_s <= clock.t + 1e-9:
            idx, vs = pending.pop(0)
            lane = road.network.get_lane(vs.lane)
            if vs.spawn_time_s > 0 and not _is_free(road, lane.position(vs.s_m, 0.0)):
                continue
            vehicle = _spawn_vehicle(road, vs, spec, clock)
            road.vehicles.append(vehicle)
            vehicle_ids[id(vehicle)] = f"veh{idx}"
            objects.append((f"veh{idx}", AgentType.VEHICLE, vehicle))
        for name, _, obj in objects:
            rec = records.setdefault(name, [np.full(num_steps, np.nan) for _ in range(4)])
            if id(obj) in removed:
                continue
            rec[0][k], rec[1][k] = obj.position
            rec[2][k], rec[3][k] = obj.heading, obj.speed
        ego_rec[:, k] = (*ego.position, ego.heading, ego.speed, 0.0, float(ego.crashed))
        for j, light in enumerate(spec.lights):
            lights[j, k] = int(light.state(clock.t))
        if k == num_steps - 1:
            break
        road.act()
        ego_rec[4, k] = ego.action.get("acceleration", 0.0) if ego.action else 0.0
        road.step(SIM_DT_S)
        for vehicle in list(road.vehicles):
            if vehicle is not ego and not isinstance(vehicle, Pedestrian) and _left_network(road, vehicle):
                road.vehicles.remove(vehicle)
                removed.add(id(vehicle))
    ego_rec[4, -1] = ego_rec[4, -2]

    names = [n for n, _, _ in objects]
    arr = np.array([records[n] for n in names]).reshape(len(names), 4, num_steps)
    present = np.isfinite(arr[:, 0])
    arr = np.nan_to_num(arr)
    return WorldLog(
        spec=spec,
        times_s=np.arange(num_steps) * SIM_DT_S,
        ids=tuple(names),
        types=tuple(t for _, t, _ in objects),
        length_m=np.array([float(o.LENGTH) for _, _, o in objects]),
        width_m=np.array([float(o.WIDTH) for _, _, o in objects]),
        x=arr[:, 0],
        y=arr[:, 1],
        heading=arr[:, 2],
        speed=arr[:, 3],
        valid=present,
        ego_x=ego_rec[0],
        ego_y=ego_rec[1],
        ego_heading=ego_rec[2],
        ego_speed=ego_rec[3],
        ego_accel=ego_rec[4],
        ego_crashed=ego_rec[5].astype(bool),
        light_states=lights,
    )
