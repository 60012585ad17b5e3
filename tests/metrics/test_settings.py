"""The sub-metric knobs a stability study turns (``evalkit.metrics.settings``), by hand; NAVSIM's values are the default."""

import numpy as np
import pytest

from evalkit.core import constants as C
from evalkit.core.types import AgentType
from evalkit.metrics.collisions import TTC_OFFSETS
from evalkit.metrics.context import map_layers
from evalkit.metrics.epdms import score_proposals
from evalkit.metrics.progress import normalised_progress
from evalkit.metrics.settings import NOMINAL, MetricSettings
from tests.helpers import agents_from, constant_speed_track, line_states, make_scene, observe


def test_nominal_is_navsim():
    assert NOMINAL.ttc_offsets == TTC_OFFSETS == (0, 3, 6, 9)
    assert MetricSettings(ttc_horizon_s=1.5).ttc_offsets == (0, 3, 6, 9, 12)
    assert MetricSettings(lk_deviation_m=0.3).changed() == {"lk_deviation_m": 0.3}
    with pytest.raises(ValueError, match="ttc_horizon_s"):
        MetricSettings(ttc_horizon_s=0.1)


def test_a_longer_ttc_horizon_sees_an_obstacle_the_nominal_one_does_not():
    """The ego brakes at 2 m/s^2 from 10 m/s (``line_states`` steps x by v(t) 0.1 s: x(3.1 s) = 21.7 m at 3.8 m/s,
    x(2.8 s) = 20.44 m at 4.4 m/s, x(4 s) = 24.4 m). Its front projected o ahead from step t reaches x + v o:
    nominal (o = 0.9 s, t <= 3.1 s) at most 21.7 + 3.42 = 25.12 m; a 1.5 s horizon (o = 1.2 s, t <= 2.8 s)
    20.44 + 5.28 = 25.72 m. A parked car's rear 25.4 m ahead of the front bumper is hit by the second projection
    only, and never by the ego."""
    rear_gap = 25.4
    x_car = C.EGO_REAR_AXLE_TO_FRONT_M + rear_gap + 4.5 / 2
    scene = make_scene(agents=agents_from([("parked", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(x_car, 0.0))]))
    states = line_states(0.0, 10.0, accel=-2.0)
    layers, obs = map_layers(scene.map, states[0, :3]), observe(scene, states)
    nominal = score_proposals(states[None], layers, obs, None)[0]
    longer = score_proposals(states[None], layers, obs, None, settings=MetricSettings(ttc_horizon_s=1.5))[0]
    assert nominal.metrics["nc"].value == 1.0 and nominal.metrics["ttc"].value == 1.0
    assert longer.metrics["ttc"].value == 0.0 and longer.metrics["nc"].value == 1.0


def test_lk_threshold_and_ep_rule():
    scene = make_scene()
    states = line_states(0.0, 10.0, y=0.8)  # 0.8 m beside the centreline for the whole 4 s
    layers, obs = map_layers(scene.map, states[0, :3]), observe(scene, states)
    assert score_proposals(states[None], layers, obs, None)[0].metrics["lk"].value == 0.0
    assert (
        score_proposals(states[None], layers, obs, None, settings=MetricSettings(lk_deviation_m=1.0))[0]
        .metrics["lk"]
        .value
        == 1.0
    )
    # 4 m of progress against a 7 m reference: 4 / 7 under the 5 m rule, 1 under a 10 m rule
    assert normalised_progress(4.0, [(4.0, 1.0), (7.0, 1.0)]).value == pytest.approx(4 / 7)
    assert normalised_progress(4.0, [(4.0, 1.0), (7.0, 1.0)], threshold_m=10.0).value == 1.0
    assert np.isfinite(NOMINAL.ep_min_progress_m)
