"""The generated worlds carry what each sub-metric needs, and the expert makes human mistakes."""

import numpy as np
import pytest

from evalkit.core.types import AgentType, TrafficLightState
from evalkit.scenarios.generators.families import FAMILIES
from evalkit.scenarios.schema import load_scene


def scenes_of(generated_dir, generated_rows, family, role=None):
    return [
        load_scene(generated_dir / f"{r['token']}.json")
        for r in generated_rows
        if r["family"] == family and (role is None or r["role"] == role)
    ]


def test_every_family_generates_loadable_scenes(generated_dir, generated_rows):
    assert {r["family"] for r in generated_rows} == set(FAMILIES)
    for path in generated_dir.glob("*.json"):
        scene = load_scene(path)
        assert scene.map.route_lane_ids, path
        assert scene.ego.history_pose.shape == (16, 3)


def test_one_stage_scenes_link_their_predecessor(generated_dir, generated_rows):
    single = [r for r in generated_rows if r["role"] == "single"]
    by_token = {r["token"]: r for r in generated_rows}
    for row in single:
        prev = by_token[row["previous_token"]]
        assert prev["role"] == "previous" and prev["original_token"] == row["token"]
        assert row["timestamp_us"] - prev["timestamp_us"] == 500_000


def test_intersection_has_connectors_lights_and_a_turn_command(generated_dir, generated_rows):
    scenes = scenes_of(generated_dir, generated_rows, "signalized_intersection")
    for scene in scenes:
        assert any(lane.is_connector for lane in scene.map.lanes)
        assert scene.traffic_lights
        assert any(p.kind.value == "intersection" for p in scene.map.polygons)
        route = set(scene.map.route_lane_ids)
        assert any(scene.map.lane(lane_id).is_connector for lane_id in route)
    states = {int(s) for sc in scenes for tl in sc.traffic_lights for s in tl.states}
    assert TrafficLightState.RED in states and TrafficLightState.GREEN in states


def test_two_way_road_has_an_oncoming_lane_off_route(generated_dir, generated_rows):
    for scene in scenes_of(generated_dir, generated_rows, "two_way_road"):
        off_route = [lane for lane in scene.map.lanes if lane.id not in scene.map.route_lane_ids]
        assert off_route
        d_route = np.diff(scene.map.lane(scene.map.route_lane_ids[0]).centerline, axis=0)[0]
        d_other = np.diff(off_route[0].centerline, axis=0)[0]
        assert np.dot(d_route, d_other) < 0  # opposite travel direction


def test_static_objects_and_pedestrians_appear(generated_dir, generated_rows):
    kinds = {
        t
        for fam in ("blocked_lane", "pedestrian_crossing")
        for sc in scenes_of(generated_dir, generated_rows, fam)
        for t in sc.agents.types
    }
    assert AgentType.PEDESTRIAN in kinds
    blocked = scenes_of(generated_dir, generated_rows, "blocked_lane")
    assert any(
        t.is_static_kind or (t == AgentType.VEHICLE and np.all(sc.agents.speed[i] == 0))
        for sc in blocked
        for i, t in enumerate(sc.agents.types)
    )


def test_roundabout_ring_is_a_connector_inside_an_intersection(generated_dir, generated_rows):
    for scene in scenes_of(generated_dir, generated_rows, "roundabout"):
        assert sum(lane.is_connector for lane in scene.map.lanes) >= 8
        assert any(p.kind.value == "intersection" for p in scene.map.polygons)


def test_two_stage_group_is_linked_and_followups_start_near_the_expert(generated_dir, generated_rows):
    originals = [r for r in generated_rows if r["role"] == "original"]
    assert len(originals) == 1
    orig = load_scene(generated_dir / f"{originals[0]['token']}.json")
    assert len(orig.identity.followup_tokens) == 5
    assert orig.identity.previous_token
    from evalkit.core.frames import relative_to_absolute_poses

    expert_end = relative_to_absolute_poses(orig.ego.current_pose, orig.ego.future_poses[-1:])[0]
    for now_tok, prev_tok in orig.identity.followup_tokens:
        now, prev = load_scene(generated_dir / f"{now_tok}.json"), load_scene(generated_dir / f"{prev_tok}.json")
        assert (
            len(now_tok) == 17
            and now.identity.role.value == "synthetic_now"
            and now.identity.previous_token == prev_tok
        )
        assert now.identity.original_token == orig.token == prev.identity.original_token
        start = now.ego.current_pose
        assert np.linalg.norm(start[:2] - expert_end[:2]) < 15.0
        # the synthetic prev frame is 0.5 s earlier on the same rollout
        assert np.allclose(prev.ego.history_pose[-5:], now.ego.history_pose[-10:-5])


def _ego_inside_red_connector(spec, seed):
    from evalkit.core.geometry import lane_polygon, points_in_polygon
    from evalkit.core.highway.export import export_map, export_tracks
    from evalkit.core.highway.world import run_world

    tracks = export_tracks(run_world(spec, 14.0, seed))
    full = export_map(spec)
    for j, lane_ids in enumerate(tracks.light_lane_ids):
        for lid in set(lane_ids) & set(full.route_lane_ids):
            ring = lane_polygon(full.lane(lid).centerline, full.lane(lid).width_m)
            inside = points_in_polygon(tracks.ego_pose[:, :2], ring)
            if np.any(inside & (tracks.light_states[j] == TrafficLightState.RED)):
                return True
    return False


def test_the_expert_sometimes_runs_a_late_amber():
    """Some late-amber experts are inside their connector while its light is red: the human's TLC is 0, so
    NAVSIM's human filter has real work. About 1 in 19 late-amber experts is (seeds 0-59 hold one, at 46); the
    search starts at 40 so that it costs two world runs, not nineteen."""
    late = 0
    for seed in range(40, 60):
        spec = FAMILIES["signalized_intersection"](np.random.default_rng(seed), "medium", 4.0)
        if spec.expert.runs_late_amber:
            late += 1
            if _ego_inside_red_connector(spec, seed):
                return
    pytest.fail(f"none of {late} late-amber experts was ever inside a red connector")


def test_corner_cutting_expert_leaves_its_lane_centre():
    from evalkit.core.geometry import point_polyline_distance
    from evalkit.core.highway.export import export_map, export_tracks
    from evalkit.core.highway.world import run_world

    for seed in range(30):
        spec = FAMILIES["curved_road"](np.random.default_rng(seed), "hard", 4.0)
        if spec.expert.corner_cut_m >= 1.0:
            break
    assert spec.expert.corner_cut_m >= 1.0, "no corner-cutting expert in 30 hard curved-road seeds"
    tracks = export_tracks(run_world(spec, 14.0, seed))
    lane_index = spec.expert.lane[2]
    arc = export_map(spec).lane(f"b>c:{lane_index}")
    from evalkit.core.frames import rear_axle_to_center

    centers = rear_axle_to_center(tracks.ego_pose)[:, :2]
    on_arc = point_polyline_distance(centers, arc.centerline) < 3.0
    assert point_polyline_distance(centers[on_arc], arc.centerline).max() > 0.5  # LK's deviation limit


def test_two_way_road_sometimes_has_a_drivable_car_park_with_parked_cars():
    from evalkit.core.geometry import points_in_polygon
    from evalkit.core.highway.export import export_map, export_tracks
    from evalkit.core.highway.world import run_world

    for seed in range(20):
        spec = FAMILIES["two_way_road"](np.random.default_rng(seed), "easy", 4.0)
        if spec.carparks:
            break
    assert spec.carparks, "no car park in 20 two-way-road seeds"
    full = export_map(spec)
    carpark = [p for p in full.polygons if p.kind.value == "carpark"]
    assert len(carpark) == 1
    tracks = export_tracks(run_world(spec, 2.0, seed))
    parked = [i for i, name in enumerate(tracks.ids) if name.startswith("static")]
    assert parked and all(tracks.types[i] == AgentType.VEHICLE for i in parked)
    pts = np.column_stack([tracks.x[parked, 0], tracks.y[parked, 0]])
    assert points_in_polygon(pts, carpark[0].ring).all()


def test_the_expert_yields_to_pedestrians_on_the_crosswalk():
    from evalkit.core.highway.world import run_world

    for seed in range(8):
        spec = FAMILIES["pedestrian_crossing"](np.random.default_rng(seed), "medium", 4.0)
        log = run_world(spec, 12.0, seed)
        assert not log.ego_crashed.any(), f"seed {seed}: the expert hit someone"
        walkers = [i for i, t in enumerate(log.types) if t == AgentType.PEDESTRIAN]
        ego_xy = np.column_stack([log.ego_x, log.ego_y])
        gaps = [np.min(np.hypot(log.x[i] - ego_xy[:, 0], log.y[i] - ego_xy[:, 1])[log.valid[i]]) for i in walkers]
        assert min(gaps) > 1.5


def test_follow_up_starts_lie_in_the_drivable_area(generated_dir, generated_rows):
    from evalkit.core.geometry import points_in_polygon
    from evalkit.core.tracker import initial_ego_state
    from evalkit.core.traffic import ego_corners

    for row in (r for r in generated_rows if r["role"].startswith("synthetic")):
        scene = load_scene(generated_dir / f"{row['token']}.json")
        ego = scene.ego
        corners = ego_corners(
            initial_ego_state(ego.current_pose, ego.history_velocity[-1], ego.history_acceleration[-1])[None]
        )[0]
        rings = [p.ring for p in scene.map.polygons if p.kind.value in ("roadblock", "intersection", "carpark")]
        inside = np.zeros(4, bool)
        for ring in rings:
            inside |= points_in_polygon(corners, ring)
        assert inside.all(), row["token"]
