import math

import numpy as np
import pytest

from evalkit.results.records import GroupResult, SceneRecord
from evalkit.sim.protocol import Group, complete_group, reweighted, two_stage_score

ROLES = {
    "o": "original",
    "p": "previous",
    "a1": "synthetic_now",
    "a2": "synthetic_now",
    "b1": "synthetic_prev",
    "b2": "synthetic_prev",
}
GROUP = Group(
    "o",
    ("o", "p", "a1", "b1", "a2", "b2"),
    (("o", "p"), ("a1", "b1"), ("a2", "b2")),
    "two_stage",
    (("a1", "b1"), ("a2", "b2")),
    "p",
)


def _record(token, epdms, start=(0.0, 0.0), endpoint=None, **kw):
    return SceneRecord(
        token=token,
        group="o",
        role=ROLES[token],
        stage=1 if token in "op" else 2,
        family="f",
        difficulty="easy",
        log_id="l",
        start_point=start,
        endpoint=endpoint,
        epdms=epdms,
        **kw,
    )


def test_kernel_weights_and_group_score_on_a_hand_made_group():
    # Stage 1: the original scores 0.8 and plans to end at (0, 0); its previous frame scores 0.6 and ends at (10, 0).
    # Follow-up starts 0.3 m and 0.8 m from each endpoint -> weights (0.940, 0.060) on both sides (spec §4.4).
    records = {
        "o": _record("o", 0.8, endpoint=(0.0, 0.0)),
        "p": _record("p", 0.6, endpoint=(10.0, 0.0)),
        "a1": _record("a1", 1.0, (0.3, 0.0)),
        "a2": _record("a2", 0.5, (0.0, 0.8)),
        "b1": _record("b1", 0.2, (10.3, 0.0)),
        "b2": _record("b2", 1.0, (10.0, -0.8)),
    }
    weighted, out = two_stage_score(GROUP, records)
    assert weighted["a1"].weight == pytest.approx(0.940, abs=5e-4)
    assert weighted["b2"].weight == pytest.approx(0.060, abs=5e-4)
    assert records["a1"].weight is None  # the inputs are not changed
    w1, w2 = weighted["a1"].weight, weighted["a2"].weight
    expected = 0.5 * (0.8 * (w1 * 1.0 + w2 * 0.5) + 0.6 * (w1 * 0.2 + w2 * 1.0))
    assert out["score"] == pytest.approx(expected)
    # a wider kernel spreads the weights and moves S_g; the records keep their EPDMS
    group = GroupResult("o", "two_stage", tuple(weighted[t] for t in GROUP.order), **out)
    wide = reweighted(group, GROUP, 10.0)
    assert wide.record("a1").weight == pytest.approx(
        math.exp(-0.09 / 20) / (math.exp(-0.09 / 20) + math.exp(-0.64 / 20))
    )
    assert wide.score != pytest.approx(group.score) and [r.epdms for r in wide.records] == [
        r.epdms for r in group.records
    ]


def test_an_invalid_stage_one_plan_falls_back_to_uniform_weights():
    records = {
        "o": _record("o", 0.0, endpoint=None),
        "p": _record("p", 1.0, endpoint=(50.0, 0.0)),
        "a1": _record("a1", 1.0, (0.3, 0.0)),
        "a2": _record("a2", 0.5, (0.0, 0.8)),
        "b1": _record("b1", 0.2, (0.3, 0.0)),
        "b2": _record("b2", 1.0, (0.0, 0.8)),
    }
    weighted, out = two_stage_score(GROUP, records)
    assert weighted["a1"].weight == weighted["a2"].weight == 0.5  # no endpoint
    assert weighted["b1"].weight == weighted["b2"].weight == 0.5  # 50 m from both: the kernel's uniform fallback
    assert out["score"] == pytest.approx(0.5 * (0.0 + 1.0 * 0.6))


def _states(speed_mps, accel_mps2=0.0):
    from evalkit.core.types import StateIndex as S

    t = np.arange(41) * 0.1
    states = np.zeros((41, 11))
    states[:, S.X] = speed_mps * t + 0.5 * accel_mps2 * t**2
    states[:, S.VELOCITY_X] = speed_mps + accel_mps2 * t
    states[:, S.ACCELERATION_X] = accel_mps2
    return states


def test_completing_a_group_gives_both_members_of_a_pair_one_ec_and_recomputes_epdms():
    from evalkit.metrics.definition import METRIC_NAMES

    ones = {m: 1.0 for m in METRIC_NAMES} | {"ec": math.nan}
    rec = lambda t, start, end=None: _record(t, 1.0, start, end, values=ones)
    records = {
        "o": rec("o", (0.0, 0.0), (0.0, 0.0)),
        "p": rec("p", (0.0, 0.0), (0.0, 0.0)),
        "a1": rec("a1", (0.0, 0.0)),
        "a2": rec("a2", (0.0, 0.0)),
        "b1": rec("b1", (0.0, 0.0)),
        "b2": rec("b2", (0.0, 0.0)),
    }
    smooth = _states(10.0)
    # (o, p): identical rollouts -> EC 1; (a1, b1): 10 m/s vs a hard brake -> EC 0 (spec §2.9); (a2, b2): b2 invalid
    states = {"o": smooth, "p": smooth, "a1": smooth, "b1": _states(10.0, -8.0), "a2": smooth}
    records["b2"] = SceneRecord(
        **{**records["b2"].__dict__, "valid": False, "values": {m: math.nan for m in METRIC_NAMES}, "epdms": 0.0}
    )
    result = complete_group(GROUP, records, states, GROUP.order)
    ec = {r.token: r.value("ec") for r in result.records}
    assert ec["o"] == ec["p"] == 1.0 and ec["a1"] == ec["b1"] == 0.0
    assert math.isnan(ec["a2"]) and math.isnan(ec["b2"])
    # EPDMS = weighted sum (ep 5, ttc 5, lk 2, hc 2, ec 2) / 16 with all multipliers 1: 14/16 where EC failed
    assert result.record("a1").epdms == pytest.approx(14 / 16) and result.record("o").epdms == 1.0
    # EC NaN leaves EC out of the weighted average (NaN-aware, spec §3.1): a2 keeps 1.0
    assert result.record("a2").epdms == 1.0
    assert [r.token for r in result.records] == list(GROUP.order)
    # each record says what its pair's EC found, not the lone frame's "no previous frame"
    detail = {r.token: r.evidence["ec"].detail for r in result.records if "ec" in r.evidence}  # b2: invalid
    assert detail["o"] == detail["p"] == "pair o / p: 36 samples compared"
    assert detail["a1"].startswith("pair a1 / b1: accel rms") and "> 0.7" in detail["a1"]
    assert detail["a2"] == "pair a2 / b2: a plan is missing"
