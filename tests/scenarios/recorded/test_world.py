"""The recorded world kept beside an imported split, and the closed-loop drive it gives (the log as the world)."""

import json

import numpy as np
import pytest

from evalkit.config import DriveSettings
from evalkit.core import constants as C
from evalkit.scenarios.imported import ImportOptions, import_split
from evalkit.scenarios.recorded.av2 import read_scenario, scenario_files
from evalkit.scenarios.recorded.commonroad import read_scenario as read_commonroad
from evalkit.scenarios.recorded.frames import world_name, world_tracks
from evalkit.scenarios.recorded.world import DIRECTORY, load_world
from evalkit.scenarios.schema import SceneFormatError, load_scene, npz_arrays, npz_bytes
from evalkit.scenarios.splits import read_manifest
from evalkit.scenarios.worlds import RECORDED, WorldError, scene_world
from evalkit.sim.closed_loop import Drive
from tests.scenarios.recorded.fixtures import write_av2, write_commonroad


@pytest.fixture()
def av2_split(tmp_path, monkeypatch):
    monkeypatch.setenv("EVALKIT_CACHE", str(tmp_path / "cache"))
    source = write_av2(tmp_path / "av2")
    done = import_split("w-av2", ImportOptions("av2"), [source])
    ((parquet, map_path),) = scenario_files(source)
    return done["directory"], read_scenario(parquet, map_path)


def first_frame(directory):
    row = next(r for r in read_manifest(directory)["scenes"] if r["role"] == "single")
    return load_scene(directory / f"{row['token']}.json")


def test_the_world_file_holds_the_log_bit_for_bit(av2_split):
    directory, log = av2_split
    tracks, ego_valid, full, doc = load_world(directory / DIRECTORY / f"{world_name(log)}.json")
    assert np.array_equal(ego_valid, log.ego_valid)
    expected = world_tracks(log)
    for name in ("x", "y", "heading", "speed", "valid", "length_m", "width_m", "ego_pose", "ego_velocity"):
        assert np.array_equal(getattr(tracks, name), getattr(expected, name)), name
    assert tracks.ids == expected.ids and tracks.types == expected.types
    assert [ln.id for ln in full.lanes] == [ln.id for ln in log.lanes] and full.route_lane_ids == ()
    assert all(np.array_equal(a.centerline, b.centerline) for a, b in zip(full.lanes, log.lanes))
    assert (doc["source"], doc["log_id"], doc["ego_id"]) == ("av2", log.log_id, "AV")


def test_a_damaged_world_file_is_named(av2_split, tmp_path):
    directory, log = av2_split
    path = directory / DIRECTORY / f"{world_name(log)}.json"
    doc = json.loads(path.read_text())
    doc["map"]["lanes"][0]["width_m"] = "wide"
    path.write_text(json.dumps(doc))
    with pytest.raises(SceneFormatError, match="map.lanes\\[0\\].width_m") as info:
        load_world(path)
    assert path.name in str(info.value)
    with pytest.raises(WorldError, match="its recorded world"):
        scene_world(first_frame(directory), 15.0, split_dir=directory)


def test_a_recorded_scene_drives_in_its_log_capped_at_the_log_end(av2_split):
    directory, log = av2_split
    scene = first_frame(directory)
    k0 = scene.extras["step"]
    world = scene_world(scene, 15.0, split_dir=directory)
    assert world.source == RECORDED and world.k0 == k0 and world.logged_until == log.num_samples
    assert world.max_horizon_s == pytest.approx((log.num_samples - 1 - k0) * C.SIM_DT_S)
    held = world_tracks(log)
    assert np.array_equal(world.tracks.x[:, : log.num_samples], held.x)
    assert np.array_equal(world.tracks.ego_pose[: log.num_samples], held.ego_pose)
    # past the log only the driver goes on, at its last velocity (for the human's last plans)
    step = world.tracks.ego_pose[log.num_samples] - world.tracks.ego_pose[log.num_samples - 1]
    last = held.ego_pose[-1] - held.ego_pose[-2]
    assert np.allclose(step[:2], last[:2])
    assert set(scene.map.route_lane_ids) <= set(world.full_map.route_lane_ids)
    assert world.driving_command(scene.ego.current_pose[:2]) == scene.ego.driving_command
    drive = Drive(scene, world, DriveSettings(15.0))
    assert drive.capped_by_log and drive.settings.horizon_s == world.max_horizon_s
    assert Drive(scene, world, DriveSettings(4.0)).capped_by_log is False
    with pytest.raises(WorldError, match="no split directory"):
        scene_world(scene, 15.0)


def test_the_lights_and_route_of_a_commonroad_world(tmp_path, monkeypatch):
    monkeypatch.setenv("EVALKIT_CACHE", str(tmp_path / "cache"))
    source = write_commonroad(tmp_path / "cr.xml")
    directory = import_split("w-cr", ImportOptions("commonroad"), [source])["directory"]
    log = read_commonroad(source)[0]
    scene = first_frame(directory)
    world = scene_world(scene, 15.0, split_dir=directory)
    assert world.tracks.light_ids == tuple(light.id for light in log.lights)
    assert np.array_equal(world.tracks.light_states[:, : log.num_samples], np.array([lt.states for lt in log.lights]))
    assert np.all(
        world.tracks.light_states[:, log.num_samples :] == world.tracks.light_states[:, [log.num_samples - 1]]
    )


def test_the_drive_ends_where_the_ego_leaves_the_log(av2_split):
    # a CommonRoad recording's car can leave before the recording ends: past that, the world has no driver to follow
    directory, log = av2_split
    npz = directory / DIRECTORY / f"{world_name(log)}.npz"
    arrays = npz_arrays(npz)
    ego_valid = arrays["ego_valid"].copy()
    ego_valid[log.num_samples - 20 :] = False
    npz.write_bytes(npz_bytes({**arrays, "ego_valid": ego_valid}))
    scene = first_frame(directory)
    world = scene_world(scene, 15.0, split_dir=directory)
    assert world.logged_until == log.num_samples - 20
    assert world.max_horizon_s == pytest.approx((log.num_samples - 21 - scene.extras["step"]) * C.SIM_DT_S)
    assert np.array_equal(world.tracks.ego_pose[: log.num_samples - 20], log.ego_pose[: log.num_samples - 20])
