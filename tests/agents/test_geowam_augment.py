"""Moving objects added to GeoWAM's training scenes: they move along the map's lanes, keep clear of the ego's logged
path, are deterministic, and only go where the scene has too few."""

import numpy as np
import pytest

from evalkit.agents.geowam.augment import AGENT_T0_INDEX, clear_of_ego, ego_path, moving_near, with_moving_objects
from evalkit.core.scene import agent_times_s
from evalkit.scenarios.schema import load_scene


@pytest.fixture(scope="module")
def scenes(generated_dir, generated_rows):
    return [load_scene(generated_dir / f"{r['token']}.json") for r in generated_rows if r["role"] == "single"]


def test_sparse_scenes_get_moving_vehicles_that_drive_along_a_lane_and_never_touch_the_ego(scenes):
    grown = 0
    for scene in scenes:
        more = with_moving_objects(scene, wanted=4, radius_m=25.0)
        added = more.agents.num_agents - scene.agents.num_agents
        assert added <= max(0, 4 - moving_near(scene, 25.0))
        if not added:
            continue
        grown += 1
        assert moving_near(more, 25.0) == moving_near(scene, 25.0) + added
        ego = ego_path(scene)
        new = slice(scene.agents.num_agents, None)
        x, y, v = more.agents.x[new], more.agents.y[new], more.agents.valid[new]
        speed = more.agents.speed[new]
        for i in range(added):
            on = v[i]
            steps = np.hypot(np.diff(x[i][on]), np.diff(y[i][on]))
            assert np.allclose(steps, speed[i][on][0] * 0.1, rtol=0.05, atol=0.05)  # constant speed, 10 Hz
            # its box never overlaps the ego's (rear axle + 1.5 m to the box centre), at any sample
            ego_c = ego[on, :2] + 1.5 * np.column_stack([np.cos(ego[on, 2]), np.sin(ego[on, 2])])
            gap = np.hypot(x[i][on] - ego_c[:, 0], y[i][on] - ego_c[:, 1])
            assert gap.min() > 1.9  # two car widths side by side at least
        again = with_moving_objects(scene, wanted=4, radius_m=25.0)  # seeded by the token
        assert again.agents.ids == more.agents.ids and np.array_equal(again.agents.x, more.agents.x)
    assert grown >= 2  # the generator's single-family logs leave room for traffic


def test_a_scene_with_enough_moving_objects_is_left_alone(scenes):
    scene = max(scenes, key=lambda s: moving_near(s, 25.0))
    assert with_moving_objects(scene, wanted=moving_near(scene, 25.0), radius_m=25.0) is scene


def test_a_vehicle_on_the_ego_path_is_refused_and_one_a_lane_over_is_not(scenes):
    scene = scenes[0]
    ego = ego_path(scene)
    heading = ego[:, 2]
    ahead = ego[:, :2] + 6.0 * np.column_stack([np.cos(heading), np.sin(heading)])  # 4.5 m between box centres
    assert not clear_of_ego(ahead, heading, ego)
    left = (
        ego[:, :2]
        + np.column_stack([-np.sin(heading), np.cos(heading)]) * 3.5
        + 1.5 * np.column_stack([np.cos(heading), np.sin(heading)])
    )
    assert clear_of_ego(left, heading, ego)
    crossing = ahead + 1.0
    assert not clear_of_ego(crossing, heading + np.pi / 2, ego)
    assert len(agent_times_s()) == len(ego) and AGENT_T0_INDEX == 15
