"""``evalkit stability``: re-scoring reproduces the runs, perturbations move what they should, the cache is reused."""

import json

import pytest

import evalkit.analysis.stability as stability_module
from evalkit.analysis.stability import PERTURBATIONS, StabilityError, group_scores, stability, to_markdown
from evalkit.cli import main
from evalkit.config import RunConfig
from evalkit.run.runner import run
from tests.helpers import make_runs


@pytest.fixture()
def runs(tiny_navhard, tmp_path):
    return make_runs(tmp_path, ("human", "stop", "constant-velocity"))


@pytest.mark.slow
def test_stability_of_three_baselines(runs, tmp_path, monkeypatch, capsys):
    dirs = [runs[a] for a in ("human", "stop", "constant-velocity")]
    study = stability(dirs, workers=1, resamples=200)
    summary = {a: json.loads((runs[a] / "summary.json").read_text())["epdms"] for a in runs}
    assert study["nominal"] == pytest.approx(summary, abs=1e-12)  # re-scored nominal = the runs' own scores
    assert set(study["perturbations"]) == {p.label for p in PERTURBATIONS}
    off = study["perturbations"]["human filter off"]["means"]
    assert off["human"] == pytest.approx(summary["human"], abs=1e-12)  # the human never fails what the human fails
    assert off["constant-velocity"] <= summary["constant-velocity"] + 1e-12  # the filter only ever forgives
    pair = next(p for p in study["pairs"] if {p["a"], p["b"]} == {"human", "constant-velocity"})
    assert pair["p_flip_metric"] == 0.0 and 0.0 <= pair["p_flip_bootstrap"] <= 1.0
    for p in study["perturbations"].values():
        assert -1.0 <= p["kendall_tau"] <= 1.0
    assert "| perturbation |" in to_markdown(study)

    def boom(*_):
        raise AssertionError("re-scored although cached")

    monkeypatch.setattr(stability_module, "_rescore_group", boom)
    assert group_scores(runs["stop"])["nominal"]  # from RUN/stability.json
    assert main(["stability", str(runs["human"]), str(runs["stop"]), "--resamples", "50"]) == 0
    assert "Kendall tau" in capsys.readouterr().out
    assert (
        main(["report", str(runs["human"]), str(runs["stop"]), "--stability", "--out", str(tmp_path / "r.html")]) == 0
    )
    assert "Ranking stability" in (tmp_path / "r.html").read_text()


@pytest.mark.slow
def test_closed_loop_runs_are_refused(tiny_navhard, tmp_path):
    closed = tmp_path / "closed"
    run(RunConfig(agent="stop", split="navhard-mini", mode="closed-loop", limit=1), closed)
    with pytest.raises(StabilityError, match="cls run"):
        group_scores(closed)
