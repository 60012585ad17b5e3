"""One set of rules for every scene: what build_scene refuses in memory, load_scene refuses on disk, with the same
field named (each case below once scored silently wrong or failed deep inside the scorer)."""

import dataclasses
import json

import numpy as np
import pytest

from evalkit.core.scene import Lane, MapPolygon, PolygonKind
from evalkit.core.types import AgentType, DrivingCommand, agent_type
from evalkit.core.validation import SceneError, check_scene
from evalkit.metrics.api import build_scene, object_tracks, score_plan
from evalkit.scenarios.schema import SceneFormatError, load_scene, npz_bytes, save_scene, scene_to_records
from tests.helpers import corridor_map, make_scene

SQUARE = np.array([[-100.0, -2.0], [300.0, -2.0], [300.0, 2.0], [-100.0, 2.0]])
LANE = corridor_map().lanes[0]


def scene_with(lanes=(LANE,), polygons=(MapPolygon("rb_a", PolygonKind.ROADBLOCK, SQUARE),), **kw):
    return dict(lanes=lanes, polygons=polygons, route_lane_ids=[ln.id for ln in lanes][:1], ego_pose=[0, 0, 0], **kw)


def refused_alike(tmp_path, build_kwargs, field, fragment):
    """build_scene refuses it naming ``field``; the same scene written to disk is refused on load, naming it too."""
    with pytest.raises(SceneError) as info:
        build_scene(**build_kwargs)
    assert info.value.field == field and fragment in str(info.value), str(info.value)
    # the same values past build_scene's check (as an older evalkit or another tool could write them)
    kwargs = dict(build_kwargs)
    good = build_scene(**scene_with())
    scene = dataclasses.replace(
        good,
        map=dataclasses.replace(
            good.map, lanes=tuple(kwargs["lanes"]), polygons=tuple(kwargs["polygons"]), route_lane_ids=("a",)
        ),
    )
    doc, arrays = scene_to_records(scene)  # written as save_scene would, without its check
    (tmp_path / doc["arrays"]).write_bytes(npz_bytes(arrays))
    path = tmp_path / f"{scene.token}.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(SceneError):
        save_scene(scene, tmp_path / "checked")
    with pytest.raises(SceneFormatError) as loaded:
        load_scene(path)
    assert loaded.value.field == field and path.name in str(loaded.value), str(loaded.value)


def test_a_closed_ring_is_refused_instead_of_giving_dac_0(tmp_path):
    closed = MapPolygon("rb_a", PolygonKind.ROADBLOCK, np.vstack([SQUARE, SQUARE[:1]]))
    refused_alike(tmp_path, scene_with(polygons=(closed,)), "map.polygons[0].ring", "closed ring")


def test_a_repeated_vertex_is_refused(tmp_path):
    repeated = MapPolygon("rb_a", PolygonKind.ROADBLOCK, np.vstack([SQUARE[:2], SQUARE[1:]]))
    refused_alike(tmp_path, scene_with(polygons=(repeated,)), "map.polygons[0].ring", "vertex 2 repeating")


def test_a_ring_without_area_is_refused(tmp_path):
    flat = MapPolygon("rb_a", PolygonKind.ROADBLOCK, np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]))
    refused_alike(tmp_path, scene_with(polygons=(flat,)), "map.polygons[0].ring", "an area of 0")


def test_a_map_with_no_drivable_polygon_is_refused():
    crossing = MapPolygon("x", PolygonKind.CROSSWALK, SQUARE)
    with pytest.raises(SceneError, match="no drivable polygon"):
        build_scene(**scene_with(polygons=(crossing,)))
    area = MapPolygon("da", PolygonKind.DRIVABLE_AREA, SQUARE)  # a map with only Argoverse 2's drivable area is fine
    assert build_scene(**scene_with(polygons=(area,))).map.polygons[0].kind is PolygonKind.DRIVABLE_AREA


def test_a_zero_speed_limit_is_refused_in_memory_as_on_disk(tmp_path):
    lane = dataclasses.replace(LANE, speed_limit_mps=0.0)
    refused_alike(tmp_path, scene_with(lanes=(lane,)), "map.lanes[0].speed_limit_mps", "> 0 [m/s]")


@pytest.mark.parametrize("limit", [float("nan"), None])
def test_a_missing_speed_limit_is_named(limit):
    with pytest.raises(SceneError, match=r"map.lanes\[0\].speed_limit_mps: expected a finite number > 0 \[m/s\]"):
        build_scene(**scene_with(lanes=(dataclasses.replace(LANE, speed_limit_mps=limit),)))


def test_a_nan_lane_width_and_an_integer_lane_id_are_refused():
    with pytest.raises(SceneError, match=r"map.lanes\[0\].width_m: expected a finite number > 0 \[m\], got nan"):
        build_scene(**scene_with(lanes=(dataclasses.replace(LANE, width_m=float("nan")),)))
    numbered = dataclasses.replace(LANE, id=7)
    with pytest.raises(SceneError, match=r"map.lanes\[0\].id: expected a non-empty string, got 7"):
        build_scene(**{**scene_with(lanes=(numbered,)), "route_lane_ids": []})


def test_the_driving_command_is_taken_by_value_and_a_wrong_one_named():
    assert build_scene(**scene_with(driving_command="left")).ego.driving_command is DrivingCommand.LEFT
    with pytest.raises(ValueError, match="driving_command: expected one of 'left', 'straight'"):
        build_scene(**scene_with(driving_command="ahead"))


def test_unobserved_samples_may_hold_nan_observed_ones_may_not():
    x = np.linspace(20.0, 40.0, 41)[None].repeat(2, 0)
    valid = np.ones((2, 41), bool)
    valid[1, 30:] = False
    x[1, 30:] = np.nan  # the car left the sensors' view: the log has no value there
    objects = object_tracks(
        ["a", "b"], ["vehicle", "vehicle"], [4.5, 4.5], [2, 2], x, x * 0, x * 0, speed=x * 0 + 5, valid=valid
    )
    scene = build_scene(**scene_with(objects=objects))
    assert np.all(scene.agents.x[1, 15 + 30 :] == 0.0)
    score_plan(scene, np.column_stack([np.arange(1, 9) * 2.0, np.zeros(8), np.zeros(8)]))  # scores: no IndexError
    x[0, 10] = np.nan
    observed = object_tracks(
        ["a", "b"],
        ["vehicle", "vehicle"],
        [4.5, 4.5],
        [2, 2],
        x,
        x * 0,
        x * 0,
        speed=np.nan_to_num(x) * 0 + 5,
        valid=valid,
    )
    with pytest.raises(SceneError, match=r"agents.x\[0, 25\]: expected a finite number, got nan at an observed"):
        build_scene(**scene_with(objects=observed))


def test_world_frame_expert_poses_are_refused_with_the_likely_cause():
    pose = [500.0, 300.0, 0.0]
    world_frame = np.column_stack([500.0 + np.arange(1, 9) * 5.0, np.full(8, 300.0), np.zeros(8)])
    with pytest.raises(SceneError, match="ego.future_poses: .*ego rear-axle frame.*world-frame poses"):
        build_scene(**{**scene_with(human_poses=world_frame), "ego_pose": pose})
    ego_frame = world_frame - [500.0, 300.0, 0.0]
    assert build_scene(**{**scene_with(human_poses=ego_frame), "ego_pose": pose}).ego.future_poses is not None


def test_argoverse_type_names_are_evalkit_types():
    assert agent_type("bus") is AgentType.VEHICLE and agent_type("riderless_bicycle") is AgentType.BICYCLE
    assert agent_type("pedestrian") is AgentType.PEDESTRIAN and agent_type(AgentType.BARRIER) is AgentType.BARRIER
    with pytest.raises(ValueError, match="object type 'tram': expected one of 'vehicle'"):
        agent_type("tram")


def test_every_hand_built_test_scene_passes():
    assert check_scene(make_scene()) is not None
    with pytest.raises(SceneError, match="lane_ids"):
        lane = Lane("p", np.array([[0.0, 0.0], [5.0, 0.0]]), 3.0, 10.0, False, "rb")
        from evalkit.core.scene import TrafficLight

        scene = make_scene()
        bad = dataclasses.replace(
            scene,
            map=dataclasses.replace(scene.map, lanes=scene.map.lanes + (lane,)),
            traffic_lights=(TrafficLight("t", ("p",), np.zeros(12, np.int8)),),
        )
        check_scene(bad)
