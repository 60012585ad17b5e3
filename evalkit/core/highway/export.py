"""The one boundary out of highway-env: its y-down world becomes the evalkit world frame here, and only here."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, StraightLane

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M, SIM_DT_S
from evalkit.core.frames import center_to_rear_axle, hwy_to_world_heading, hwy_to_world_xy
from evalkit.core.highway.spec import EdgeInfo, WorldSpec
from evalkit.core.highway.world import WorldLog
from evalkit.core.scene import Lane, MapPolygon, PolygonKind, SceneMap
from evalkit.core.tracks import Tracks

SAMPLE_STEP_M = 1.0
ENDPOINT_TOLERANCE_M = 1.0


def lane_id(index: tuple[str, str, int]) -> str:
    return f"{index[0]}>{index[1]}:{index[2]}"


def _stations(lane: AbstractLane) -> np.ndarray:
    if isinstance(lane, StraightLane):
        return np.array([0.0, lane.length])
    return np.linspace(0.0, lane.length, max(2, int(np.ceil(lane.length / SAMPLE_STEP_M)) + 1))


def _edge_line(lane: AbstractLane, lateral_m: float) -> np.ndarray:
    """Points (P, 2) in highway-env's frame along ``lane`` at a lateral offset (positive = right of travel)."""
    return np.array([lane.position(s, lateral_m) for s in _stations(lane)])


@dataclass(frozen=True)
class WorldTracks(Tracks):
    """A :class:`WorldLog` in the evalkit world frame: its objects as :class:`Tracks` (box centres, 0 where not
    ``valid``); the ego at its rear axle."""

    times_s: np.ndarray
    ego_pose: np.ndarray
    """(T, 3) rear-axle x, y [m], heading [rad]."""
    ego_velocity: np.ndarray
    """(T, 2) body frame [m/s]."""
    ego_acceleration: np.ndarray
    """(T, 2) body frame [m/s^2]: (applied longitudinal command, v * yaw rate)."""
    ego_crashed: np.ndarray
    light_ids: tuple[str, ...]
    light_lane_ids: tuple[tuple[str, ...], ...]
    light_states: np.ndarray


def export_tracks(log: WorldLog) -> WorldTracks:
    xy = hwy_to_world_xy(np.stack([log.x, log.y], axis=-1))
    heading = hwy_to_world_heading(log.heading)
    ego_center = np.column_stack(
        [hwy_to_world_xy(np.column_stack([log.ego_x, log.ego_y])), hwy_to_world_heading(log.ego_heading)]
    )
    ego_pose = center_to_rear_axle(ego_center, EGO_REAR_AXLE_TO_CENTER_M)
    yaw_rate = np.gradient(np.unwrap(ego_pose[:, 2]), SIM_DT_S)
    network = log.spec.network
    light_lanes = tuple(
        tuple(lane_id((a, b, i)) for a, b in light.edges for i in range(len(network.graph[a][b])))
        for light in log.spec.lights
    )
    return WorldTracks(
        times_s=log.times_s,
        ids=log.ids,
        types=log.types,
        length_m=log.length_m,
        width_m=log.width_m,
        x=np.where(log.valid, xy[..., 0], 0.0),
        y=np.where(log.valid, xy[..., 1], 0.0),
        heading=np.where(log.valid, heading, 0.0),
        speed=log.speed,
        valid=log.valid,
        ego_pose=ego_pose,
        ego_velocity=np.column_stack([log.ego_speed, np.zeros_like(log.ego_speed)]),
        ego_acceleration=np.column_stack([log.ego_accel, log.ego_speed * yaw_rate]),
        ego_crashed=log.ego_crashed,
        light_ids=tuple(light.id for light in log.spec.lights),
        light_lane_ids=light_lanes,
        light_states=log.light_states,
    )


def export_map(spec: WorldSpec) -> SceneMap:
    """The whole road network of ``spec`` as a :class:`SceneMap` in the world frame."""
    graph = spec.network.graph
    items = [((a, b, i), lane) for a in graph for b in graph[a] for i, lane in enumerate(graph[a][b])]
    starts = {idx: lane.position(0.0, 0.0) for idx, lane in items}
    ends = {idx: lane.position(lane.length, 0.0) for idx, lane in items}
    successors = {idx: [] for idx, _ in items}
    predecessors = {idx: [] for idx, _ in items}
    for idx, _ in items:
        for nxt, nlanes in graph.get(idx[1], {}).items():
            for j in range(len(nlanes)):
                other = (idx[1], nxt, j)
                if np.linalg.norm(starts[other] - ends[idx]) < ENDPOINT_TOLERANCE_M:
                    successors[idx].append(other)
                    predecessors[other].append(idx)

    lanes, polygons = [], []
    for (a, b), lanes_ab in ((edge, graph[edge[0]][edge[1]]) for edge in ((u, v) for u in graph for v in graph[u])):
        info = spec.edges.get((a, b), EdgeInfo())
        ref = lanes_ab[0]
        s_mid = ref.length / 2.0
        lateral = [
            ref.local_coordinates(ln.position(ln.local_coordinates(ref.position(s_mid, 0))[0], 0))[1] for ln in lanes_ab
        ]
        order = np.argsort(lateral)  # most negative lateral = leftmost
        for rank, i in enumerate(order):
            lane = lanes_ab[i]
            left = lane_id((a, b, int(order[rank - 1]))) if rank > 0 else None
            right = lane_id((a, b, int(order[rank + 1]))) if rank + 1 < len(order) else None
            lanes.append(
                Lane(
                    id=lane_id((a, b, i)),
                    centerline=hwy_to_world_xy(_edge_line(lane, 0.0)),
                    width_m=float(lane.width_at(0.0)),
                    speed_limit_mps=float(lane.speed_limit or 20.0),
                    is_connector=info.connector,
                    roadblock_id=f"{a}>{b}",
                    successors=tuple(lane_id(s) for s in successors[(a, b, i)]),
                    predecessors=tuple(lane_id(p) for p in predecessors[(a, b, i)]),
                    left_neighbor=left,
                    right_neighbor=right,
                )
            )
        if info.drivable and not info.connector:
            leftmost, rightmost = lanes_ab[order[0]], lanes_ab[order[-1]]
            ring = np.vstack(
                [
                    _edge_line(leftmost, -leftmost.width_at(0) / 2.0),
                    _edge_line(rightmost, rightmost.width_at(0) / 2.0)[::-1],
                ]
            )
            polygons.append(MapPolygon(f"roadblock:{a}>{b}", PolygonKind.ROADBLOCK, hwy_to_world_xy(ring)))
    for kind, rings in (
        (PolygonKind.INTERSECTION, spec.intersections),
        (PolygonKind.CARPARK, spec.carparks),
        (PolygonKind.CROSSWALK, spec.crosswalks),
    ):
        for i, ring in enumerate(rings):
            polygons.append(MapPolygon(f"{kind.value}:{i}", kind, hwy_to_world_xy(np.asarray(ring, float))))
    route = tuple(lane_id((a, b, i)) for a, b in spec.route_edges for i in range(len(graph[a][b])))
    return SceneMap(lanes=tuple(lanes), polygons=tuple(polygons), route_lane_ids=route)
