"""The scorer's map context: which lane a scene starts in, and a map it cannot start from."""

import numpy as np
import pytest

from evalkit.core.scene import SceneMap
from evalkit.metrics.context import map_layers, starting_lane
from tests.helpers import corridor_map


def test_the_ego_starts_in_the_lane_it_stands_in_and_its_speed_limit_is_the_centrelines():
    layers = map_layers(corridor_map(), np.array([0.0, 0.0, 0.0]))
    assert starting_lane(corridor_map(), np.array([0.0, 0.0, 0.0])).id == "a"
    assert layers.centerline_speed_limit_mps == 15.0
    np.testing.assert_array_equal(layers.centerline, [[-100.0, 0.0], [300.0, 0.0]])


def test_a_map_without_a_lane_is_refused_with_what_is_missing():
    with pytest.raises(ValueError, match="holds no lane"):
        map_layers(SceneMap((), (), ()), np.array([0.0, 0.0, 0.0]))
