"""The map rules of recorded logs: lanes from boundaries, roadblocks, the route from the logged path."""

import numpy as np
import pytest

from evalkit.scenarios.recorded.maps import (
    DEFAULT_SPEED_LIMIT_MPS,
    clean_ring,
    extend_unambiguous,
    group_roadblocks,
    lane_from_boundaries,
    route_chain,
    route_lane_ids,
)


def straight(lane_id, y, direction=1.0, **kw):
    xs = np.array([0.0, 50.0])[:: int(direction)]
    return lane_from_boundaries(
        lane_id,
        np.column_stack([xs, np.full(2, y + 1.75 * direction)]),
        np.column_stack([xs, np.full(2, y - 1.75 * direction)]),
        **kw,
    )


def test_a_ring_loses_its_repeated_and_closing_vertices():
    ring = np.array([[0, 0], [1, 0], [1, 0], [1, 1], [0, 1], [0, 0]], dtype=float)
    assert clean_ring(ring).tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]]


def test_a_lane_from_its_boundaries():
    lane = straight("a", 0.0)
    assert lane.width_m == pytest.approx(3.5)
    assert lane.centerline[:, 1] == pytest.approx(0.0)
    assert len(lane.polygon) == 4 and lane.speed_limit_mps == DEFAULT_SPEED_LIMIT_MPS
    with pytest.raises(ValueError, match="lane narrow: its boundaries are 0.20 m apart"):
        lane_from_boundaries("narrow", np.array([[0, 0.1], [9, 0.1]]), np.array([[0, -0.1], [9, -0.1]]))
    with pytest.raises(ValueError, match="lane z: speed limit 0.0"):
        straight("z", 0.0, speed_limit_mps=0.0)


def test_neighbours_that_run_the_other_way_are_another_roadblock():
    lanes = group_roadblocks(
        [
            straight("a", 0.0, left_neighbor="b"),
            straight("b", 3.5, right_neighbor="a", left_neighbor="c"),
            straight("c", 7.0, direction=-1.0, left_neighbor="b"),
        ]
    )
    blocks = {lane.id: lane.roadblock_id for lane in lanes}
    assert blocks["a"] == blocks["b"] != blocks["c"]
    assert route_lane_ids(lanes, ["a"]) == ("a", "b")


def test_the_route_follows_the_lanes_the_path_drives_on():
    lanes = group_roadblocks([straight("a", 0.0), straight("b", 3.5), straight("back", 0.0, direction=-1.0)])
    path = np.array([[5.0, 0.0, 0.0], [20.0, 0.5, 0.1], [30.0, 3.4, 0.0], [45.0, 3.5, 0.0]])
    # on lane a (the lane running the other way holds the same points: the heading picks a), then b
    assert route_chain(lanes, path) == ["a", "b"]
    assert route_chain(lanes, path[:2] * [1, 1, 0] + [0, 0, np.pi]) == ["back"]


def test_past_the_log_the_route_goes_on_only_where_the_road_does_not_fork():
    lanes = [
        straight("a", 0.0, successors=["b"]),
        straight("b", 0.0, successors=["c", "d"]),
        straight("c", 0.0),
        straight("d", 0.0),
    ]
    assert extend_unambiguous(lanes, ["a"]) == ["a", "b"]  # b forks: the log does not say which way
    assert extend_unambiguous(lanes, ["a"], max_m=0.0) == ["a"]
