import numpy as np
import pytest
from highway_env.road.road import RoadNetwork

from evalkit.core.frames import (
    absolute_to_relative_poses,
    hwy_to_world_heading,
    hwy_to_world_xy,
    relative_to_absolute_poses,
    world_to_hwy_xy,
)
from evalkit.core.highway.export import export_map, export_tracks
from evalkit.core.highway.spec import EdgeInfo, ExpertSpec, WorldSpec
from evalkit.core.highway.world import run_world
from evalkit.scenarios.cutting import driving_command
from evalkit.scenarios.generators.road_shapes import arc, straight


def test_mirror_is_its_own_inverse_and_flips_heading():
    xy = np.array([[3.0, 4.0], [-1.0, 2.5]])
    assert np.array_equal(world_to_hwy_xy(hwy_to_world_xy(xy)), xy)
    assert hwy_to_world_heading(np.pi / 2) == pytest.approx(-np.pi / 2)


def test_relative_and_absolute_poses_invert_each_other():
    origin = np.array([10.0, -5.0, 2.0])
    local = np.array([[1.0, 2.0, 0.1], [-3.0, 0.5, -2.9]])
    assert np.allclose(absolute_to_relative_poses(origin, relative_to_absolute_poses(origin, local)), local)
    ahead = relative_to_absolute_poses(np.array([0.0, 0.0, np.pi / 2]), np.array([[1.0, 0.0, 0.0]]))
    assert np.allclose(ahead[0, :2], [0.0, 1.0])  # x forward of a north-facing ego is north


def _turning_world(right_on_screen: bool) -> WorldSpec:
    """An eastbound lane, a 90-degree turn that is a right (or left) turn as highway-env draws it, then a straight."""
    net = RoadNetwork()
    net.add_lane("a", "b", straight([0, 0], [60, 0], speed_limit=10.0))
    r = 20.0
    sign = 1.0 if right_on_screen else -1.0  # y-down: a right turn heads towards +y on screen
    center = np.array([60.0, sign * r])
    end = center + r * np.array([1.0, 0.0])
    net.add_lane("b", "c", arc(center, r, [60.0, 0.0], end, right_on_screen, speed_limit=8.0))
    net.add_lane("c", "d", straight(end, end + np.array([0.0, sign * 100.0]), speed_limit=10.0))
    expert = ExpertSpec(("a", "b", 0), 30.0, 8.0, 8.0, "d")
    return WorldSpec(
        "test",
        "easy",
        net,
        {("b", "c"): EdgeInfo(connector=True, drivable=False)},
        expert,
        route_edges=[("a", "b"), ("b", "c"), ("c", "d")],
    )


@pytest.mark.parametrize("right_on_screen", [True, False])
def test_a_right_turn_in_highway_env_is_a_right_turn_in_evalkit(right_on_screen):
    spec = _turning_world(right_on_screen)
    tracks = export_tracks(run_world(spec, 12.0, seed=0))
    heading = np.unwrap(tracks.ego_pose[:, 2])
    turned = heading[-1] - heading[0]
    if right_on_screen:
        assert turned == pytest.approx(-np.pi / 2, abs=0.15)  # clockwise seen from above (z-up)
        assert tracks.ego_pose[-1, 1] < -10.0  # heading south: eastbound, then right
    else:
        assert turned == pytest.approx(np.pi / 2, abs=0.15)
        assert tracks.ego_pose[-1, 1] > 10.0
    full_map = export_map(spec)
    command = driving_command(spec, full_map, tracks.ego_pose[0, :2])
    assert command.value == ("right" if right_on_screen else "left")


def test_lanes_keep_right_hand_traffic_and_neighbour_sides():
    net = RoadNetwork()
    for k in range(2):  # highway-env: lane id 1 is at larger y, i.e. below lane 0 on screen = right of travel
        net.add_lane("a", "b", straight([0, 4.0 * k], [100, 4.0 * k]))
    spec = WorldSpec("test", "easy", net, {}, ExpertSpec(("a", "b", 0), 10.0, 5.0, 5.0, "b"), route_edges=[("a", "b")])
    m = export_map(spec)
    lane0, lane1 = m.lane("a>b:0"), m.lane("a>b:1")
    assert lane1.centerline[0, 1] < lane0.centerline[0, 1]  # in the z-up world the right lane has smaller y
    assert lane0.right_neighbor == "a>b:1" and lane1.left_neighbor == "a>b:0"
    assert lane0.left_neighbor is None and lane1.right_neighbor is None
