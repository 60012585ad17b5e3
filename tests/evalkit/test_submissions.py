import json
import pickle

import numpy as np
import pytest

from agents.submission import SubmissionError, load_submission, write_submission
from evalkit.cli import main
from evalkit.results import merged_leaderboard
from evalkit.runner import RunConfig, run


def test_rescoring_a_runs_own_trajectories_reproduces_its_scores(tiny_navhard, tmp_path):
    first = run(RunConfig(agent="human", split="navhard-mini", limit=2), tmp_path / "human")
    assert main(["score", "--trajectories", str(tmp_path / "human" / "trajectories.json"), "--label", "replayed",
                 "--split", "navhard-mini", "--limit", "2", "--out", str(tmp_path / "replayed")]) == 0
    again = json.loads((tmp_path / "replayed" / "summary.json").read_text())
    assert again["agent"] == "replayed" and again["epdms"] == first["epdms"]
    assert again["stage_one"] == first["stage_one"]


def test_missing_tokens_are_invalid_scenes_with_the_reason(tiny_navhard, tmp_path):
    run(RunConfig(agent="human", split="navhard-mini", limit=1), tmp_path / "h")
    doc = json.loads((tmp_path / "h" / "trajectories.json").read_text())
    dropped = sorted(doc["trajectories"])[0]
    del doc["trajectories"][dropped]
    (tmp_path / "partial.json").write_text(json.dumps(doc))
    summary = run(RunConfig(agent="submission", agent_params={"path": str(tmp_path / "partial.json")}, split="navhard-mini", limit=1), tmp_path / "p")
    assert summary["invalid_scenes"] == 1
    assert any(dropped in reason for reason in summary["invalid_reasons"])


def test_submission_validation_names_file_token_and_expectation(tmp_path):
    path = tmp_path / "bad.json"
    write_submission(path, {"t1": np.zeros((8, 3))}, "x", "navhard-mini")
    assert set(load_submission(path)) == {"t1"}
    doc = json.loads(path.read_text())
    doc["trajectories"]["t2"] = [[0, 0, 0]] * 7
    path.write_text(json.dumps(doc))
    with pytest.raises(SubmissionError, match=r"bad.json: trajectories\['t2'\]: .*expected 8 poses"):
        load_submission(path)
    path.write_text(json.dumps({"format": "other"}))
    with pytest.raises(SubmissionError, match="field 'format'"):
        load_submission(path)


def test_navsim_pickles_need_explicit_trust(tmp_path):
    class Trajectory:
        def __init__(self, poses):
            self.poses = poses

    Trajectory.__module__ = "navsim.common.dataclasses"
    Trajectory.__qualname__ = "Trajectory"
    import sys
    import types

    fake = types.ModuleType("navsim.common.dataclasses")
    fake.Trajectory = Trajectory
    sys.modules.setdefault("navsim", types.ModuleType("navsim"))
    sys.modules.setdefault("navsim.common", types.ModuleType("navsim.common"))
    sys.modules["navsim.common.dataclasses"] = fake
    try:
        blob = pickle.dumps({"team_name": "t", "first_stage_predictions": [{"tok": Trajectory(np.zeros((8, 3)))}],
                             "second_stage_predictions": [{}]})
    finally:
        for name in ("navsim.common.dataclasses", "navsim.common", "navsim"):
            sys.modules.pop(name, None)
    path = tmp_path / "submission.pkl"
    path.write_bytes(blob)
    with pytest.raises(SubmissionError, match="--trust-pickle"):
        load_submission(path)
    assert load_submission(path, trust_pickle=True)["tok"].shape == (8, 3)


def test_leaderboard_ranks_runs_and_refuses_incomparable_ones(tiny_navhard, tmp_path):
    run(RunConfig(agent="human", split="navhard-mini", limit=2), tmp_path / "h")
    run(RunConfig(agent="stop", split="navhard-mini", limit=2), tmp_path / "s")
    table = merged_leaderboard([tmp_path / "s", tmp_path / "h"])
    assert table.index("| human |") < table.index("| stop |")
    assert "\\begin{tabular}" in merged_leaderboard([tmp_path / "h"], "latex")
    assert merged_leaderboard([tmp_path / "h"], "csv").startswith("method,stage,NC")
    run(RunConfig(agent="stop", split="navhard-mini", stages=1, limit=1), tmp_path / "s1")
    with pytest.raises(ValueError, match="stages 1 differs"):
        merged_leaderboard([tmp_path / "h", tmp_path / "s1"])
