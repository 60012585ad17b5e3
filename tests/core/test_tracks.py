import numpy as np
import pytest

from evalkit.core.tracks import Tracks
from evalkit.core.traffic import TrafficFrames
from evalkit.core.types import AgentType


def _frames():
    t = np.arange(5, dtype=float)
    return TrafficFrames(
        ids=("a", "b", "c"),
        types=(AgentType.VEHICLE, AgentType.PEDESTRIAN, AgentType.VEHICLE),
        length_m=np.array([4.0, 0.5, 5.0]),
        width_m=np.array([2.0, 0.5, 2.2]),
        x=np.stack([t, t + 10, t + 20]),
        y=np.zeros((3, 5)),
        heading=np.zeros((3, 5)),
        speed=np.ones((3, 5)),
        valid=np.ones((3, 5), bool),
        reactive=np.array([True, False, True]),
    )


def test_a_subset_cuts_objects_and_samples_and_keeps_the_holders_own_fields():
    cut = _frames().subset(np.array([True, False, True]), slice(1, 3))
    assert isinstance(cut, TrafficFrames) and cut.ids == ("a", "c") and cut.types[1] is AgentType.VEHICLE
    assert cut.x.tolist() == [[1.0, 2.0], [21.0, 22.0]] and cut.x.flags.c_contiguous
    assert cut.reactive.tolist() == [True, True] and cut.length_m.tolist() == [4.0, 5.0]  # per-object fields follow
    by_index = _frames().subset([2, 0])
    assert by_index.ids == ("c", "a") and by_index.x.shape == (2, 5)


def test_corners_are_the_boxes_at_every_sample():
    corners = _frames().corners()
    assert corners.shape == (3, 5, 4, 2)
    assert corners[0, 0, :, 0].max() == pytest.approx(2.0) and corners[0, 0, :, 1].max() == pytest.approx(1.0)
    assert Tracks.PER_SAMPLE == ("x", "y", "heading", "speed", "valid")
