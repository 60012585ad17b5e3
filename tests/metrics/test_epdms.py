import math

import pytest

from evalkit.metrics.definition import METRIC_VERSION
from evalkit.metrics.epdms import SceneScore, epdms, human_filter
from evalkit.metrics.progress import normalised_progress


def test_worked_example_from_the_spec():
    # NC 1, DAC 1, DDC 0.5, TLC 1, EP 0.8, TTC 1, LK 0, HC 1, EC 1 -> 0.5 * (4 + 5 + 0 + 2 + 2) / 16
    values = dict(nc=1.0, dac=1.0, ddc=0.5, tlc=1.0, ep=0.8, ttc=1.0, lk=0.0, hc=1.0, ec=1.0)
    assert epdms(values) == pytest.approx(0.40625)


def test_missing_ec_drops_out_with_its_weight():
    values = dict(nc=1.0, dac=1.0, ddc=1.0, tlc=1.0, ep=0.5, ttc=1.0, lk=1.0, hc=1.0, ec=math.nan)
    assert epdms(values) == pytest.approx((2.5 + 5 + 2 + 2) / 14)


def test_human_filter_turns_a_shared_failure_into_one_and_the_product_follows():
    agent = dict(nc=1.0, dac=1.0, ddc=1.0, tlc=0.0, ep=0.9, ttc=0.0, lk=0.0, hc=1.0, ec=0.0)
    human = dict(nc=1.0, dac=1.0, ddc=1.0, tlc=0.0, ep=1.0, ttc=0.0, lk=1.0, hc=1.0, ec=0.0)
    filtered = human_filter(agent, human)
    assert filtered["tlc"] == 1.0 and filtered["ttc"] == 1.0
    assert filtered["lk"] == 0.0  # the human kept its lane
    assert filtered["ec"] == 0.0  # EC is never filtered
    assert epdms(agent) == 0.0
    assert epdms(filtered) == pytest.approx((5 * 0.9 + 5 * 1 + 0 + 2 + 0) / 16)


def test_a_human_half_does_not_filter_but_a_zero_lifts_a_half():
    agent = dict(nc=0.5, dac=1.0, ddc=0.5, tlc=1.0, ep=1.0, ttc=1.0, lk=1.0, hc=1.0, ec=1.0)
    assert human_filter(agent, dict(agent, nc=0.5))["nc"] == 0.5
    assert human_filter(agent, dict(agent, ddc=0.0))["ddc"] == 1.0


def test_a_score_that_disagrees_with_its_sub_scores_cannot_be_built():
    values = dict(nc=1.0, dac=1.0, ddc=1.0, tlc=1.0, ep=1.0, ttc=1.0, lk=1.0, hc=1.0, ec=1.0)
    SceneScore("t", {}, values, 1.0)
    with pytest.raises(AssertionError, match="disagrees"):
        SceneScore("t", {}, values, 0.0)  # NAVSIM #158: all sub-scores 1 but score 0
    assert METRIC_VERSION.startswith("epdms-navsim-v2")


@pytest.mark.parametrize(
    "agent, pool, expected",
    [
        (10.0, [(10.0, 1.0), (20.0, 1.0)], 0.5),  # normalised by PDM-Closed's 20 m
        (10.0, [(10.0, 1.0), (20.0, 0.0)], 1.0),  # PDM-Closed collided: it drops out, the agent's own 10 m
        (8.0, [(8.0, 1.0), (20.0, 0.5)], 0.8),  # quirk: a multiplier of 0.5 halves the reference
        (3.0, [(3.0, 1.0), (4.0, 1.0)], 1.0),  # normaliser under 5 m: EP = 1
        (30.0, [(30.0, 1.0), (20.0, 1.0)], 1.0),  # further than PDM-Closed without infractions
        (10.0, [(10.0, 0.0), (20.0, 1.0)], 0.5),  # v2: the agent's own infraction does not mask its EP
        (0.0, [(0.0, 1.0), (20.0, 1.0)], 0.0),  # stopped in place
    ],
)
def test_ep_normalisation(agent, pool, expected):
    assert normalised_progress(agent, pool).value == pytest.approx(expected)


def test_on_a_scene_the_filter_lifts_a_red_light_the_human_also_ran_and_the_score_follows():
    from evalkit.metrics.api import human_metrics
    from evalkit.metrics.epdms import assemble
    from evalkit.metrics.result import invalid
    from tests.helpers import corridor_map, line_states, make_scene, red_light, score

    scene = make_scene(scene_map=corridor_map(connector_at=(30.0, 50.0)), lights=[red_light()])
    agent = score(scene, line_states(0.0, 10.0))  # front bumper reaches the red connector at 2.6 s
    reference = score(scene, line_states(0.0, 6.0))  # stops short of it: 24 m, no infraction
    assert agent.metrics["tlc"].value == 0.0 and reference.multiplier_product == 1.0
    no_ec = invalid("ec", "no previous frame")

    careful_human = human_metrics(score(scene, line_states(0.0, 5.0)))
    unfiltered = assemble("t", agent, reference, no_ec, careful_human)
    assert unfiltered.values["tlc"] == 0.0 and unfiltered.score == 0.0 and unfiltered.filtered == ()
    # EP: the normaliser is max(40 m x 0, 24 m x 1) = 24 m, so the agent's 40 m gives EP = 1
    assert unfiltered.progress_normaliser_m == pytest.approx(24.0, abs=1e-6)
    assert unfiltered.values["ep"] == 1.0

    red_running_human = human_metrics(score(scene, line_states(0.0, 10.0)))
    assert red_running_human["ep"].value == 1.0  # normalised by itself
    filtered = assemble("t", agent, reference, no_ec, red_running_human)
    assert filtered.values["tlc"] == 1.0 and filtered.filtered == ("tlc",)
    assert filtered.metrics["tlc"].value == 0.0  # the agent's own result is kept as evidence
    assert filtered.multiplier_product == 1.0
    assert filtered.score == pytest.approx((5 * 1 + 5 * 1 + 2 * 1 + 2 * 1) / 14)
