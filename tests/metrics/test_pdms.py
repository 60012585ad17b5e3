"""PDMS (NAVSIM v1.1): its formula, v1.1's masked EP, comfort on the simulated states alone, and the scorer's PDMS path.

Checked against NAVSIM v1.1's code and docs (read, not copied): ``docs/metrics.md`` gives PDMS = NC x DAC x
(5 TTC + 5 EP + 2 C + 0 DDC) / 12; ``pdm_scorer.py``'s ``_aggregate_scores`` multiplies each proposal's raw progress
by its own multiplier product before normalising by the best of them, and at or below the 5 m threshold gives 1, or
0 to a proposal whose product is 0; ``_calculate_is_comfortable`` checks nuPlan's six comfort bounds over the 41
simulated time points with no history.
"""

import math

import pytest

from evalkit.metrics.api import ScoringOptions, score_plan, score_rollout
from evalkit.metrics.comfort import history_comfort, simulated_comfort
from evalkit.metrics.definition import EPDMS, PDMS, definition
from evalkit.metrics.progress import masked_progress, normalised_progress
from evalkit.scenarios.schema import load_scene
from tests.helpers import line_states, make_scene


def test_formula_worked_by_hand_and_ddc_moves_nothing():
    values = dict(nc=1.0, dac=1.0, ep=0.5, ttc=1.0, c=0.0, ddc=1.0)
    assert PDMS.score(values) == pytest.approx((5 * 0.5 + 5 * 1 + 2 * 0) / 12)  # 0.625
    assert PDMS.score(dict(values, ddc=0.0)) == PDMS.score(values)  # weight 0 (NAVSIM v1.1, navsim #14)
    assert PDMS.score(dict(values, nc=0.5)) == pytest.approx(0.3125)  # a static object: half
    assert PDMS.score(dict(values, dac=0.0)) == 0.0  # the metric fails: off the road
    assert PDMS.names == ("nc", "dac", "ep", "ttc", "c", "ddc") and PDMS.filtered == ()


def test_definitions_are_named_and_an_unknown_one_is_refused():
    assert definition(None) is EPDMS and definition("pdms") is PDMS
    assert PDMS.version != EPDMS.version
    with pytest.raises(ValueError, match="metric: expected one of epdms, pdms"):
        definition("pdm")


@pytest.mark.parametrize(
    "progress, product, pool, expected",
    [
        (10.0, 1.0, [(10.0, 1.0), (20.0, 1.0)], 0.5),
        (10.0, 0.0, [(10.0, 0.0), (20.0, 1.0)], 0.0),  # v1.1: the agent's own infraction masks its progress
        (10.0, 0.5, [(10.0, 0.5), (20.0, 0.5)], 0.5),  # 5 m of 10 m
        (20.0, 1.0, [(20.0, 1.0), (30.0, 0.5)], 1.0),  # the reference's infraction shrinks the normaliser to 15 m
        (3.0, 1.0, [(3.0, 1.0), (4.0, 1.0)], 1.0),  # at or below 5 m: 1 ...
        (3.0, 0.0, [(3.0, 0.0), (4.0, 1.0)], 0.0),  # ... or 0 with a product of 0
    ],
)
def test_masked_progress(progress, product, pool, expected):
    assert masked_progress(progress, product, pool).value == pytest.approx(expected)


def test_masked_progress_differs_from_v2_where_the_agent_has_an_infraction():
    pool = [(10.0, 0.0), (20.0, 1.0)]
    assert normalised_progress(10.0, pool).value == pytest.approx(0.5)  # v2 divides the raw progress
    assert masked_progress(10.0, 0.0, pool).value == 0.0


def test_comfort_reads_the_simulated_states_only():
    smooth = line_states(0.0, 10.0)[None]
    braking = line_states(0.0, 15.0, accel=-6.0)[None]  # beyond the -4.05 m/s^2 longitudinal bound
    assert simulated_comfort(smooth)[0].value == 1.0
    result = simulated_comfort(braking)[0]
    assert result.value == 0.0 and "lon_accel" in result.detail
    # an uncomfortable past fails HC but not C: PDMS has no history
    past = line_states(-20.0, 14.0, accel=-6.0, steps=14)
    assert history_comfort(smooth, past)[0].value == 0.0
    assert simulated_comfort(smooth)[0].value == 1.0


def test_scoring_a_rollout_off_the_road_gives_ep_0_under_pdms_but_not_under_epdms():
    scene = make_scene()  # a 4 m wide straight road along x
    from evalkit.core.traffic import TrafficInput, log_replay

    drifting = line_states(0.0, 10.0, heading=0.3)  # leaves the road within a second
    reference = line_states(0.0, 10.0)
    frames = log_replay(TrafficInput.from_scene(scene), drifting)
    pdms = score_rollout(
        scene, drifting, frames, ScoringOptions(metric="pdms", traffic="log"), reference_states=reference
    )
    epdms = score_rollout(
        scene, drifting, frames, ScoringOptions(traffic="log", human_filter=False), reference_states=reference
    )
    assert pdms.values["dac"] == 0.0 and pdms.values["ep"] == 0.0 and pdms.score == 0.0
    assert epdms.values["ep"] > 0.9  # v2: raw progress / the reference's 40 m
    assert set(pdms.values) == set(PDMS.names) and pdms.metric_version == PDMS.version
    straight = score_rollout(
        scene,
        reference,
        log_replay(TrafficInput.from_scene(scene), reference),
        ScoringOptions(metric="pdms", traffic="log"),
        reference_states=reference,
    )
    assert straight.values == dict(nc=1.0, dac=1.0, ep=1.0, ttc=1.0, c=1.0, ddc=1.0) and straight.score == 1.0


def test_pdms_has_no_human_filter_and_no_ec(generated_dir, generated_rows):
    row = next(r for r in generated_rows if r["role"] == "single")
    scene = load_scene(generated_dir / f"{row['token']}.json")
    prev = load_scene(generated_dir / f"{row['previous_token']}.json")
    _, prev_states = score_plan(prev, prev.ego.future_poses)
    result, _ = score_plan(
        scene, scene.ego.future_poses, ScoringOptions(metric="pdms"), previous_states=prev_states, previous_offset_s=0.5
    )
    assert result.human is None and result.filtered == () and "ec" not in result.values and "hc" not in result.values
    assert result.score == pytest.approx(PDMS.score(result.values)) and not math.isnan(result.score)
    with pytest.raises(ValueError, match="pdms has no human filter"):
        ScoringOptions(metric="pdms", human_filter=True)
