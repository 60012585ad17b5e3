"""``evalkit agreement``: its statistics by hand, a run against itself, and a real pseudo / closed-loop pairing."""

import json

import numpy as np
import pytest

from evalkit.analysis.agreement import agreement, kendall_tau_b, pearson, ranks, spearman, to_markdown, write
from evalkit.cli import main
from tests.helpers import make_runs


def test_the_statistics_by_hand():
    x, y = np.array([1.0, 2.0, 3.0]), np.array([1.0, 3.0, 2.0])
    # dx = (-1, 0, 1), dy = (-1, 1, 0): cov 1, variances 2 and 2 -> r = 1 / 2
    assert pearson(x, y) == 0.5 and spearman(x, y) == 0.5
    # pairs (1,2) +/+, (1,3) +/+, (2,3) +/- -> (1 + 1 - 1) / 3
    assert kendall_tau_b(x, y) == pytest.approx(1 / 3)
    assert kendall_tau_b(x, -x) == -1.0 and pearson(x, -x) == -1.0  # a reversed ranking fails completely
    assert ranks(np.array([0.5, 0.1, 0.5])).tolist() == [2.5, 1.0, 2.5]  # ties share their mean rank
    assert np.isnan(pearson(np.ones(3), x))  # a constant predictor predicts nothing


@pytest.fixture()
def runs(tiny_navhard, tmp_path):
    out = make_runs(tmp_path, ("human", "stop", "constant-velocity"))
    closed = make_runs(tmp_path / "closed", ("human", "stop"), mode="closed-loop")
    return dict(out, **{f"{a}-cl": d for a, d in closed.items()})


@pytest.mark.slow
def test_a_run_against_itself_agrees_exactly_and_a_real_pairing_is_reported(runs, tmp_path, capsys):
    itself = agreement([(runs[a], runs[a]) for a in ("human", "stop", "constant-velocity")], resamples=50)
    for key in ("pearson_r", "spearman_rho", "kendall_tau"):
        assert itself["predictors"]["two_stage"][key] == 1.0
    assert itself["scenes"] == 3 and len(itself["disagreements"]) == 9 and itself["disagreements"][0]["gap"] == 0.0

    study = agreement([(runs["human"], runs["human-cl"]), (runs["stop"], runs["stop-cl"])], resamples=50)
    assert study["planners"] == ["human", "stop"] and study["predictors"]["two_stage"]["points"] == 6
    means = study["means"]
    assert means["human"]["closed"] > means["stop"]["closed"]  # the human drives better than standing still
    assert study["predictors"]["two_stage"]["kendall_tau"] == 1.0  # and the pseudo-simulation ranks them so
    assert means["human"]["neg_ade"] == 0.0  # the human's plan is the logged future
    write(study, tmp_path / "study")
    assert json.loads((tmp_path / "study" / "agreement.json").read_text())["scenes"] == 3
    assert (tmp_path / "study" / "agreement.svg").read_text().startswith("<svg")
    assert "| predictor of CLS |" in to_markdown(study)

    assert (
        main(
            [
                "agreement",
                str(runs["human"]),
                str(runs["human-cl"]),
                str(runs["stop"]),
                str(runs["stop-cl"]),
                "--resamples",
                "20",
                "--record-worst",
                "1",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "two-stage EPDMS" in out
    worst = study["disagreements"][0]
    recording = runs[f"{worst['agent']}-cl"] / "recordings" / f"{worst['group']}.rrd"
    assert recording.stat().st_size > 10_000 and str(recording) in out
    assert main(["agreement", str(runs["human"])]) == 2
    assert "expected pairs of runs" in capsys.readouterr().out
    assert main(["agreement", str(runs["human-cl"]), str(runs["human"])]) == 2  # a closed-loop run is no pseudo run
    assert main(["agreement", str(runs["human"]), str(runs["stop-cl"])]) == 2  # two planners are not one pairing
