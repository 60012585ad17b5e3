import dataclasses
import io
import json
import zipfile

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evalkit.core.types import AgentType
from evalkit.scenarios.schema import SceneFormatError, load_scene, npz_bytes, save_scene
from tests.helpers import agents_from, constant_speed_track, corridor_map, make_scene, red_light


def rich_scene():
    agents = agents_from(
        [
            ("v1", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(30.0, 8.0)),
            ("p1", AgentType.PEDESTRIAN, 0.7, 0.7, constant_speed_track(50.0, 1.2, y=-6.0, heading=np.pi / 2)),
            ("c1", AgentType.TRAFFIC_CONE, 0.5, 0.5, constant_speed_track(80.0, 0.0, y=1.0)),
        ]
    )
    agents.valid[1, :5] = False
    return make_scene(scene_map=corridor_map(connector_at=(60.0, 80.0)), agents=agents, lights=[red_light()])


def assert_scenes_equal(a, b):
    assert a.identity == b.identity
    assert a.extras == b.extras
    assert a.ego.driving_command == b.ego.driving_command
    for name in ("history_pose", "history_velocity", "history_acceleration", "future_poses"):
        assert np.array_equal(getattr(a.ego, name), getattr(b.ego, name))
    for name in ("length_m", "width_m", "x", "y", "heading", "speed", "valid"):
        assert np.array_equal(getattr(a.agents, name), getattr(b.agents, name))
    assert a.agents.ids == b.agents.ids and a.agents.types == b.agents.types
    assert a.map.route_lane_ids == b.map.route_lane_ids
    for la, lb in zip(a.map.lanes, b.map.lanes, strict=True):
        assert np.array_equal(la.centerline, lb.centerline)
        assert (la.id, la.width_m, la.successors, la.is_connector, la.direction) == (
            lb.id,
            lb.width_m,
            lb.successors,
            lb.is_connector,
            lb.direction,
        )
    for pa, pb in zip(a.map.polygons, b.map.polygons, strict=True):
        assert pa.id == pb.id and pa.kind == pb.kind and np.array_equal(pa.ring, pb.ring)
    for ta, tb in zip(a.traffic_lights, b.traffic_lights, strict=True):
        assert ta.id == tb.id and ta.lane_ids == tb.lane_ids and np.array_equal(ta.states, tb.states)


def test_round_trip_is_exact_and_byte_stable(tmp_path):
    scene = rich_scene()
    path = save_scene(scene, tmp_path / "a")
    loaded = load_scene(path)
    assert_scenes_equal(scene, loaded)
    again = save_scene(loaded, tmp_path / "b")
    assert again.read_bytes() == path.read_bytes()
    assert again.with_suffix(".npz").read_bytes() == path.with_suffix(".npz").read_bytes()


def test_a_recorded_scene_says_so_and_a_generated_one_writes_nothing_new(tmp_path):
    scene = rich_scene()
    assert "recorded" not in json.loads(save_scene(scene, tmp_path / "g").read_text())["identity"]
    marked = dataclasses.replace(scene, identity=dataclasses.replace(scene.identity, recorded=True))
    path = save_scene(marked, tmp_path / "r")
    assert json.loads(path.read_text())["identity"]["recorded"] is True
    assert load_scene(path).identity.recorded and not load_scene(tmp_path / "g" / path.name).identity.recorded
    edit_json(path, lambda d: d["identity"].__setitem__("recorded", "yes"))
    expect_error(path, "identity.recorded", "true or false")


def test_generated_scenes_round_trip(generated_dir):
    for path in sorted(generated_dir.glob("*.json"))[:30]:
        scene = load_scene(path)
        out = save_scene(scene, generated_dir.parent / "copy")
        assert out.read_bytes() == path.read_bytes()


# --- one test per kind of validation error -----------------------------------------------------
@pytest.fixture()
def saved(tmp_path):
    path = save_scene(rich_scene(), tmp_path)
    return path


def edit_json(path, fn):
    doc = json.loads(path.read_text())
    fn(doc)
    path.write_text(json.dumps(doc))


def edit_npz(path, fn):
    npz = path.with_suffix(".npz")
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    fn(arrays)
    npz.write_bytes(npz_bytes(arrays))


def expect_error(path, field, expected_fragment):
    with pytest.raises(SceneFormatError) as info:
        load_scene(path)
    msg = str(info.value)
    assert str(path.name) in msg or path.with_suffix(".npz").name in msg
    assert info.value.field == field, msg
    assert expected_fragment in msg, msg


def test_missing_field(saved):
    edit_json(saved, lambda d: d["identity"].pop("token"))
    expect_error(saved, "identity.token", "required")


def test_wrong_type(saved):
    edit_json(saved, lambda d: d["map"]["lanes"][0].__setitem__("width_m", "wide"))
    expect_error(saved, "map.lanes[0].width_m", "finite number [m]")


def test_out_of_range_unit(saved):
    edit_json(saved, lambda d: d["map"]["lanes"][1].__setitem__("speed_limit_mps", -3.0))
    expect_error(saved, "map.lanes[1].speed_limit_mps", "> 0.0 [m/s]")


def test_bad_enum(saved):
    edit_json(saved, lambda d: d["identity"].__setitem__("role", "stage3"))
    expect_error(saved, "identity.role", "one of 'single'")


def test_unknown_reference(saved):
    edit_json(saved, lambda d: d["map"]["lanes"][0].__setitem__("successors", ["nowhere"]))
    expect_error(saved, "map.lanes[0].successors", "ids of lanes")


def test_light_on_a_plain_lane_is_rejected(saved):
    edit_json(saved, lambda d: d["traffic_lights"][0].__setitem__("lane_ids", ["a"]))
    expect_error(saved, "traffic_lights[0].lane_ids", "lane connectors")


def test_duplicate_ids(saved):
    edit_json(saved, lambda d: d["agents"].__setitem__("ids", ["v1", "v1", "c1"]))
    expect_error(saved, "agents.ids", "unique")


def test_wrong_shape(saved):
    edit_npz(saved, lambda a: a.__setitem__("ego.history_pose", np.vstack([a["ego.history_pose"]] * 2)))
    expect_error(saved, "arrays[ego.history_pose]", "shape (16, 3)")  # 32 samples: longer than 1.5 s


def test_a_shorter_past_must_be_shorter_in_every_array(saved):
    edit_npz(saved, lambda a: a.__setitem__("ego.history_pose", a["ego.history_pose"][1:]))
    expect_error(saved, "arrays[ego.history_velocity]", "shape (15, 2)")


def test_wrong_dtype(saved):
    edit_npz(saved, lambda a: a.__setitem__("agents.valid", a["agents.valid"].astype(float)))
    expect_error(saved, "arrays[agents.valid]", "bool")


def test_non_finite_value(saved):
    def poison(a):
        a["agents.x"][1, 7] = np.nan

    edit_npz(saved, poison)
    expect_error(saved, "arrays[agents.x]", "index (1, 7)")


def test_bad_light_code(saved):
    def poison(a):
        a["traffic_lights.states"][0, 2] = 9

    edit_npz(saved, poison)
    expect_error(saved, "arrays[traffic_lights.states]", "codes in")


def test_point_counts_must_match(saved):
    edit_json(saved, lambda d: d["map"]["lanes"][0].__setitem__("num_points", 5))
    expect_error(saved, "arrays[map.lane_points]", "sum of")


def test_missing_array(saved):
    edit_npz(saved, lambda a: a.pop("ego.future_poses"))
    expect_error(saved, "arrays[ego.future_poses]", "(8, 3)")


def test_version_mismatch(saved):
    edit_json(saved, lambda d: d.__setitem__("format_version", 99))
    expect_error(saved, "format_version", "1 (this evalkit)")


def test_invalid_json(saved):
    saved.write_text("{not json")
    expect_error(saved, "<file>", "valid UTF-8 JSON")


def test_missing_npz(saved):
    saved.with_suffix(".npz").unlink()
    expect_error(saved, "arrays", "existing NPZ")


def test_pickled_arrays_are_refused(saved):
    npz = saved.with_suffix(".npz")
    with zipfile.ZipFile(npz, "a") as zf:
        import io

        buf = io.BytesIO()
        np.lib.format.write_array(buf, np.array([{"evil": 1}], dtype=object), allow_pickle=True)
        zf.writestr("extra.npy", buf.getvalue())
    expect_error(saved, "arrays", "non-object")


def test_missing_file(tmp_path):
    with pytest.raises(SceneFormatError, match="existing scene JSON"):
        load_scene(tmp_path / "nope.json")


def test_scenes_from_other_data_round_trip_lane_polygons_10hz_lights_no_past_no_expert(tmp_path):
    from evalkit.core.scene import AGENT_NUM_SAMPLES, Lane, TrafficLight
    from evalkit.metrics.api import build_scene
    from tests.helpers import corridor_map

    base = corridor_map(connector_at=(12.0, 22.0))
    polygon = np.array([[2.0, -2.0], [22.0, -2.0], [22.0, 2.0], [2.0, 2.0]])
    lanes = tuple(Lane(**{**ln.__dict__, "polygon": polygon}) if ln.id == "c" else ln for ln in base.lanes)
    light = TrafficLight("L0", ("c",), (np.arange(AGENT_NUM_SAMPLES) % 3).astype(np.int8))
    scene = build_scene(
        lanes=lanes,
        polygons=base.polygons,
        route_lane_ids=base.route_lane_ids,
        ego_pose=[0, 0, 0.1],
        ego_velocity=[3.0, 0.0],
        traffic_lights=[light],
    )
    back = load_scene(save_scene(scene, tmp_path))
    assert np.array_equal(back.map.lane("c").polygon, polygon) and back.map.lane("a").polygon is None
    assert back.traffic_lights[0].is_10hz and np.array_equal(back.traffic_lights[0].states, light.states)
    assert not back.ego.has_history and back.ego.future_poses is None
    assert np.array_equal(back.ego.current_pose, [0, 0, 0.1])
    # the same scene without the JSON's "expert_future": false is a damaged file, named as such
    doc = json.loads((tmp_path / "scene.json").read_text())
    del doc["ego"]["expert_future"]
    (tmp_path / "scene.json").write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match=r"arrays\[ego.future_poses\]"):
        load_scene(tmp_path / "scene.json")


# --- damaged files: physical ranges, archives and documents that once gave tracebacks -------------
def test_a_finite_but_absurd_ego_speed_is_refused_with_its_range(saved):
    def speed(a):
        a["ego.history_velocity"][-1, 0] = 1.0e6

    edit_npz(saved, speed)
    expect_error(saved, "arrays[ego.history_velocity]", "|value| <= 100 [m/s; ego body frame]")


@pytest.mark.parametrize(
    "name, index, value, fragment",
    [
        ("agents.speed", (0, 3), -250.0, "|value| <= 100 [m/s]"),
        ("agents.length_m", (1,), 400.0, "|value| <= 50 [m]"),
        ("agents.x", (0, 0), 3.0e7, "|value| <= 1e+07 [m; world; box centre]"),
        ("ego.history_acceleration", (2, 1), 80.0, "|value| <= 50 [m/s^2; ego body frame]"),
        ("ego.future_poses", (7, 0), 5.0e3, "|value| <= 1000 [m, m, rad; ego rear-axle frame]"),
    ],
)
def test_values_outside_their_physical_range_are_refused(saved, name, index, value, fragment):
    def poison(a):
        a[name][index] = value

    edit_npz(saved, poison)
    expect_error(saved, f"arrays[{name}]", fragment)


def test_utm_sized_world_coordinates_are_accepted(tmp_path):
    scene = rich_scene()
    shifted = save_scene(_shifted(scene, 6.6e5, 4.0e6), tmp_path)
    assert load_scene(shifted).ego.current_pose[1] == pytest.approx(scene.ego.current_pose[1] + 4.0e6)


def _shifted(scene, dx, dy):
    from dataclasses import replace

    shift = np.array([dx, dy])
    lanes = tuple(replace(ln, centerline=ln.centerline + shift) for ln in scene.map.lanes)
    polys = tuple(replace(p, ring=p.ring + shift) for p in scene.map.polygons)
    agents = replace(scene.agents, x=scene.agents.x + dx, y=scene.agents.y + dy)
    pose = scene.ego.history_pose + np.array([dx, dy, 0.0])
    return replace(
        scene,
        map=replace(scene.map, lanes=lanes, polygons=polys),
        agents=agents,
        ego=replace(scene.ego, history_pose=pose),
    )


def test_a_zero_byte_npz_is_a_scene_format_error(saved):
    saved.with_suffix(".npz").write_bytes(b"")
    expect_error(saved, "arrays", "NPZ archive")


def test_an_npz_header_declaring_a_huge_shape_is_refused_before_allocating(saved):
    npz = saved.with_suffix(".npz")
    with np.load(npz) as data:
        arrays = {k: data[k] for k in data.files}
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for key, arr in arrays.items():
            member = io.BytesIO()
            np.lib.format.write_array(member, arr)
            raw = member.getvalue()
            if key == "agents.x":  # the header claims 10^7 x 10^7 floats (800 TB); the data is what it was
                header = np.lib.format.header_data_from_array_1_0(arr)
                header["shape"] = (10**7, 10**7)
                fake = io.BytesIO()
                np.lib.format.write_array_header_1_0(fake, header)
                raw = fake.getvalue() + raw[len(raw) - arr.nbytes :]
            zf.writestr(f"{key}.npy", raw)
    npz.write_bytes(buf.getvalue())
    expect_error(saved, "arrays", "declares shape (10000000, 10000000)")


def test_deeply_nested_json_is_a_scene_format_error(saved):
    saved.write_text("[" * 100_000 + "]" * 100_000)
    expect_error(saved, "<file>", "a scene JSON document")


def test_an_arrays_name_with_a_directory_is_refused(saved):
    edit_json(saved, lambda d: d.__setitem__("arrays", "../elsewhere.npz"))
    expect_error(saved, "arrays", "a file name beside the JSON")


def test_a_directory_in_place_of_the_json_is_a_scene_format_error(tmp_path):
    (tmp_path / "scene.json").mkdir()
    with pytest.raises(SceneFormatError, match="readable scene JSON"):
        load_scene(tmp_path / "scene.json")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=4096))
def test_arbitrary_json_bytes_give_only_a_scene_format_error(saved, data):
    saved.write_bytes(data)
    try:
        load_scene(saved)
    except SceneFormatError:
        pass


json_values = st.recursive(
    st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=30,
)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.sampled_from(["identity", "map", "traffic_lights", "agents", "ego", "extras", "arrays"]), json_values)
def test_any_json_value_in_any_top_level_field_gives_only_a_scene_format_error(saved, key, value):
    doc = json.loads(saved.read_text())
    doc[key] = value
    path = saved.with_name("edited.json")
    path.write_text(json.dumps(doc))
    try:
        load_scene(path)
    except SceneFormatError:
        pass


@pytest.fixture(scope="module")
def pristine_npz(tmp_path_factory) -> bytes:
    return save_scene(rich_scene(), tmp_path_factory.mktemp("pristine")).with_suffix(".npz").read_bytes()


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.integers(0, 10_000), st.binary(min_size=1, max_size=64))
def test_corruptednpz_bytes_give_only_a_scene_format_error(saved, pristine_npz, offset, garbage):
    npz, original = saved.with_suffix(".npz"), pristine_npz
    at = offset % len(original)
    npz.write_bytes(original[:at] + garbage + original[at + len(garbage) :])
    try:
        load_scene(saved)
    except SceneFormatError:
        pass


def test_the_ego_footprint_round_trips_and_the_pacifica_writes_nothing(tmp_path):
    from evalkit.core.scene import EgoFootprint

    scene = rich_scene()
    assert "footprint" not in json.loads(save_scene(scene, tmp_path / "p").read_text())["ego"]
    fusion = EgoFootprint(4.872, 1.852, 1.425)
    path = save_scene(dataclasses.replace(scene, ego=dataclasses.replace(scene.ego, footprint=fusion)), tmp_path / "f")
    assert json.loads(path.read_text())["ego"]["footprint"] == {
        "length_m": 4.872,
        "width_m": 1.852,
        "rear_axle_to_center_m": 1.425,
    }
    assert load_scene(path).ego.footprint == fusion
    edit_json(path, lambda d: d["ego"]["footprint"].__setitem__("width_m", 0.0))
    expect_error(path, "ego.footprint.width_m", "> 0")
