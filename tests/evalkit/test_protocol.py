import pytest

from evalkit.protocol import Group, two_stage_score


def test_kernel_weights_and_group_score_on_a_hand_made_group():
    # Stage 1: the original scores 0.8 and plans to end at (0, 0); its previous frame scores 0.6 and ends at (10, 0).
    # Follow-up starts 0.3 m and 0.8 m from each endpoint -> weights (0.940, 0.060) on both sides (spec §4.4).
    group = Group("o", ("o", "p", "a1", "b1", "a2", "b2"), (), "two_stage", (("a1", "b1"), ("a2", "b2")), "p")
    records = {
        "o": {"epdms": 0.8, "endpoint": [0.0, 0.0]},
        "p": {"epdms": 0.6, "endpoint": [10.0, 0.0]},
        "a1": {"epdms": 1.0, "start_point": [0.3, 0.0]}, "a2": {"epdms": 0.5, "start_point": [0.0, 0.8]},
        "b1": {"epdms": 0.2, "start_point": [10.3, 0.0]}, "b2": {"epdms": 1.0, "start_point": [10.0, -0.8]},
    }
    out = two_stage_score(group, records)
    assert records["a1"]["weight"] == pytest.approx(0.940, abs=5e-4)
    assert records["b2"]["weight"] == pytest.approx(0.060, abs=5e-4)
    w1, w2 = records["a1"]["weight"], records["a2"]["weight"]
    expected = 0.5 * (0.8 * (w1 * 1.0 + w2 * 0.5) + 0.6 * (w1 * 0.2 + w2 * 1.0))
    assert out["score"] == pytest.approx(expected)


def test_an_invalid_stage_one_plan_falls_back_to_uniform_weights():
    group = Group("o", ("o", "p", "a1", "b1", "a2", "b2"), (), "two_stage", (("a1", "b1"), ("a2", "b2")), "p")
    records = {"o": {"epdms": 0.0, "endpoint": None}, "p": {"epdms": 1.0, "endpoint": [50.0, 0.0]},
               "a1": {"epdms": 1.0, "start_point": [0.3, 0.0]}, "a2": {"epdms": 0.5, "start_point": [0.0, 0.8]},
               "b1": {"epdms": 0.2, "start_point": [0.3, 0.0]}, "b2": {"epdms": 1.0, "start_point": [0.0, 0.8]}}
    out = two_stage_score(group, records)
    assert records["a1"]["weight"] == records["a2"]["weight"] == 0.5  # no endpoint
    assert records["b1"]["weight"] == records["b2"]["weight"] == 0.5  # 50 m from both: the kernel's uniform fallback
    assert out["score"] == pytest.approx(0.5 * (0.0 + 1.0 * 0.6))
