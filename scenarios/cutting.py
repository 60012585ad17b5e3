"""Cut scenes out of a recorded world (already in the evalkit world frame)."""

from __future__ import annotations

import hashlib

import numpy as np

from evalkit.core.constants import HISTORY_NUM_STEPS, NUM_SIM_STEPS, SCENE_RADIUS_M, TRAJECTORY_NUM_POSES
from evalkit.core.frames import absolute_to_relative_poses, normalize_angle
from evalkit.core.geometry import point_polyline_distance, project_to_polyline
from evalkit.core.highway.export import WorldTracks, lane_id
from evalkit.core.highway.spec import WorldSpec
from evalkit.core.scene import (
    AGENT_NUM_SAMPLES,
    LIGHT_NUM_SAMPLES,
    LIGHT_T0_INDEX,
    AgentTracks,
    EgoLog,
    Lane,
    Scene,
    SceneIdentity,
    SceneMap,
    TrafficLight,
)
from evalkit.core.types import DrivingCommand

COMMAND_LOOKAHEAD_M = 60.0
TURN_THRESHOLD_RAD = 0.35
STEPS_PER_LIGHT_SAMPLE = 5


def make_token(*parts: object, synthetic: bool = False) -> str:
    """Deterministic hex token (16 digits for real frames, 17 for synthetic ones, as in NAVSIM)."""
    digest = hashlib.sha256("|".join(str(p) for p in parts).encode()).hexdigest()
    return digest[: 17 if synthetic else 16]


def crop_map(full: SceneMap, center_xy: np.ndarray, radius_m: float = SCENE_RADIUS_M) -> SceneMap:
    """Lanes and polygons within ``radius_m`` of ``center_xy``; references to dropped lanes are removed."""
    kept = [ln for ln in full.lanes if point_polyline_distance(center_xy[None], ln.centerline)[0] <= radius_m]
    ids = {ln.id for ln in kept}

    def keep(refs):
        return tuple(r for r in refs if r in ids)

    lanes = tuple(
        Lane(
            id=ln.id,
            centerline=ln.centerline,
            width_m=ln.width_m,
            speed_limit_mps=ln.speed_limit_mps,
            is_connector=ln.is_connector,
            roadblock_id=ln.roadblock_id,
            successors=keep(ln.successors),
            predecessors=keep(ln.predecessors),
            left_neighbor=ln.left_neighbor if ln.left_neighbor in ids else None,
            right_neighbor=ln.right_neighbor if ln.right_neighbor in ids else None,
            direction=ln.direction,
            polygon=ln.polygon,
        )
        for ln in kept
    )
    polygons = tuple(
        pg
        for pg in full.polygons
        if point_polyline_distance(center_xy[None], np.vstack([pg.ring, pg.ring[:1]]))[0] <= radius_m
    )
    return SceneMap(lanes=lanes, polygons=polygons, route_lane_ids=keep(full.route_lane_ids))


def driving_command(spec: WorldSpec, full: SceneMap, ego_xy: np.ndarray) -> DrivingCommand:
    """The command along the generated world's route (:func:`command_along`)."""
    return command_along([full.lane(lane_id((a, b, 0))) for a, b in spec.route_edges], ego_xy)


def command_along(chain: list[Lane], ego_xy: np.ndarray) -> DrivingCommand:
    """LEFT / RIGHT when a run of connectors of the route ``chain`` (its lanes in driving order) that turns by more
    than 0.35 rad starts within 60 m ahead (or is under the ego); STRAIGHT otherwise. Headings are measured in the
    world frame (counter-clockwise = left)."""
    lengths = [float(np.sum(np.linalg.norm(np.diff(ln.centerline, axis=0), axis=1))) for ln in chain]
    starts = np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
    dists = [point_polyline_distance(ego_xy[None], ln.centerline)[0] for ln in chain]
    current = int(np.argmin(dists))
    s_ego = starts[current] + project_to_polyline(ego_xy[None], chain[current].centerline)[0][0]
    i = 0
    while i < len(chain):
        if not chain[i].is_connector:
            i += 1
            continue
        j = i
        while j + 1 < len(chain) and chain[j + 1].is_connector:
            j += 1
        chain_end = starts[j] + lengths[j]
        if s_ego <= chain_end and starts[i] - s_ego <= COMMAND_LOOKAHEAD_M:
            turn = 0.0
            for ln in chain[i : j + 1]:
                d0, d1 = ln.centerline[1] - ln.centerline[0], ln.centerline[-1] - ln.centerline[-2]
                turn += float(normalize_angle(np.arctan2(d1[1], d1[0]) - np.arctan2(d0[1], d0[0])))
            if turn > TURN_THRESHOLD_RAD:
                return DrivingCommand.LEFT
            if turn < -TURN_THRESHOLD_RAD:
                return DrivingCommand.RIGHT
            return DrivingCommand.STRAIGHT
        i = j + 1
    return DrivingCommand.STRAIGHT


def cut_agents(tracks: WorldTracks, k0: int, ego_xy: np.ndarray, radius_m: float = SCENE_RADIUS_M) -> AgentTracks:
    """Objects seen within ``radius_m`` of the ego during the scene window around log index ``k0``."""
    window = slice(k0 - HISTORY_NUM_STEPS, k0 + NUM_SIM_STEPS + 1)
    dist = np.hypot(tracks.x[:, window] - ego_xy[0], tracks.y[:, window] - ego_xy[1])
    keep = np.any(tracks.valid[:, window] & (dist <= radius_m), axis=1)
    return AgentTracks(**tracks.subset(keep, window).track_fields())


def cut_lights(tracks: WorldTracks, k0: int, scene_map: SceneMap) -> tuple[TrafficLight, ...]:
    idx = k0 + STEPS_PER_LIGHT_SAMPLE * (np.arange(LIGHT_NUM_SAMPLES) - LIGHT_T0_INDEX)
    ids = {ln.id for ln in scene_map.lanes}
    out = []
    for j, light_id in enumerate(tracks.light_ids):
        lanes = tuple(lane_id for lane_id in tracks.light_lane_ids[j] if lane_id in ids)
        if lanes:
            out.append(TrafficLight(light_id, lanes, tracks.light_states[j, idx].astype(np.int8)))
    return tuple(out)


def cut_scene(
    spec: WorldSpec, tracks: WorldTracks, full_map: SceneMap, k0: int, identity: SceneIdentity, extras: dict
) -> Scene:
    """The real (logged) frame at log index ``k0``: history -1.5 s, expert future 4 s."""
    if k0 - HISTORY_NUM_STEPS < 0 or k0 + NUM_SIM_STEPS >= len(tracks.times_s):
        raise ValueError(f"log index {k0} leaves no room for 1.5 s of history and 4 s of future")
    hist = slice(k0 - HISTORY_NUM_STEPS, k0 + 1)
    pose0 = tracks.ego_pose[k0]
    future_idx = k0 + 5 * (np.arange(TRAJECTORY_NUM_POSES) + 1)
    scene_map = crop_map(full_map, pose0[:2])
    ego = EgoLog(
        history_pose=np.ascontiguousarray(tracks.ego_pose[hist]),
        history_velocity=np.ascontiguousarray(tracks.ego_velocity[hist]),
        history_acceleration=np.ascontiguousarray(tracks.ego_acceleration[hist]),
        future_poses=absolute_to_relative_poses(pose0, tracks.ego_pose[future_idx]),
        driving_command=driving_command(spec, full_map, pose0[:2]),
    )
    return Scene(
        identity=identity,
        map=scene_map,
        traffic_lights=cut_lights(tracks, k0, scene_map),
        agents=cut_agents(tracks, k0, pose0[:2]),
        ego=ego,
        extras=extras,
    )


assert AGENT_NUM_SAMPLES == HISTORY_NUM_STEPS + NUM_SIM_STEPS + 1
