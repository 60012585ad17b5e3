"""FastRoad takes highway-env's decisions: the same worlds driven through highway-env's own Road and through
FastRoad give identical logs (every object's pose and speed at every step, the ego's, crashes)."""

import numpy as np
import pytest
from highway_env.road.road import Road

from evalkit.core.highway.world import run_world
from evalkit.scenarios.generators.families import FAMILIES

FIELDS = (
    "x",
    "y",
    "heading",
    "speed",
    "valid",
    "ego_x",
    "ego_y",
    "ego_heading",
    "ego_speed",
    "ego_accel",
    "ego_crashed",
)


# a dense straight highway (lane changes), circular lanes and junction successors (the searched lane chain), and
# a family with static obstacles (the object pairs of the collision loop)
@pytest.mark.parametrize(
    "family, difficulty",
    [
        ("highway_cruise", "hard"),
        ("roundabout", "hard"),
        ("signalized_intersection", "medium"),
        ("blocked_lane", "hard"),
    ],
)
def test_fast_road_gives_highway_envs_log(family, difficulty):
    logs = [
        run_world(FAMILIES[family](np.random.default_rng(11), difficulty, 4.0), 6.05, 5, road) for road in (Road, None)
    ]
    plain, fast = logs[0], logs[1]
    assert plain.ids == fast.ids and len(plain.ids) > 5
    for name in FIELDS:
        assert np.array_equal(getattr(plain, name), getattr(fast, name)), name
