import json
import pickle

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from evalkit.agents.submission import SubmissionError, load_submission, write_submission
from evalkit.cli import main
from evalkit.results.rundir import RunDir
from evalkit.results.tables import merged_leaderboard
from evalkit.run.runner import RunConfig, run


def test_rescoring_a_runs_own_trajectories_reproduces_its_scores(tiny_navhard, tmp_path):
    first = run(RunConfig(agent="human", split="navhard-mini", limit=2), tmp_path / "human")
    assert (
        main(
            [
                "score",
                "--trajectories",
                str(tmp_path / "human" / "trajectories.json"),
                "--label",
                "replayed",
                "--split",
                "navhard-mini",
                "--limit",
                "2",
                "--out",
                str(tmp_path / "replayed"),
            ]
        )
        == 0
    )
    again = RunDir(tmp_path / "replayed").summary()
    assert again.agent == "replayed" and again.score == first.score
    assert again.stage_one == first.stage_one


def test_missing_tokens_are_invalid_scenes_with_the_reason(tiny_navhard, tmp_path):
    run(RunConfig(agent="human", split="navhard-mini", limit=1), tmp_path / "h")
    doc = json.loads((tmp_path / "h" / "trajectories.json").read_text())
    dropped = sorted(doc["trajectories"])[0]
    del doc["trajectories"][dropped]
    (tmp_path / "partial.json").write_text(json.dumps(doc))
    summary = run(
        RunConfig(
            agent="submission", agent_params={"path": str(tmp_path / "partial.json")}, split="navhard-mini", limit=1
        ),
        tmp_path / "p",
    )
    assert summary.invalid_scenes == 1
    assert any(dropped in reason for reason in summary.invalid_reasons)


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
        blob = pickle.dumps(
            {
                "team_name": "t",
                "first_stage_predictions": [{"tok": Trajectory(np.zeros((8, 3)))}],
                "second_stage_predictions": [{}],
            }
        )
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
    with pytest.raises(ValueError, match="stages differs: .* has 2, .* has 1; runs must be comparable"):
        merged_leaderboard([tmp_path / "h", tmp_path / "s1"])


# --- damaged and mismatched submissions: refused with the file named, or counted in the summary ------------------
def _own_trajectories(tmp_path):
    run(RunConfig(agent="human", split="navhard-mini", limit=1), tmp_path / "h")
    return json.loads((tmp_path / "h" / "trajectories.json").read_text())


def _score(tmp_path, doc_or_bytes, *extra):
    path = tmp_path / "sub.json"
    path.write_bytes(doc_or_bytes if isinstance(doc_or_bytes, bytes) else json.dumps(doc_or_bytes).encode())
    out = tmp_path / "scored"
    return main(
        ["score", "--trajectories", str(path), "--split", "navhard-mini", "--limit", "1", "--out", str(out), *extra]
    ), out


def test_a_submission_for_another_split_or_with_no_matching_token_is_refused(tiny_navhard, tmp_path, capsys):
    doc = _own_trajectories(tmp_path)
    assert _score(tmp_path, {**doc, "split": "navtest"})[0] == 2
    assert "made for split 'navtest', not 'navhard-mini'" in capsys.readouterr().out
    assert _score(tmp_path, {**doc, "trajectories": {"nope": [[0.0, 0.0, 0.0]] * 8}})[0] == 2
    assert "none of its 1 trajectories is for a scene" in " ".join(capsys.readouterr().out.split())


def test_unknown_and_missing_tokens_are_counted_in_the_summary(tiny_navhard, tmp_path, capsys):
    doc = _own_trajectories(tmp_path)
    dropped = sorted(doc["trajectories"])[0]
    del doc["trajectories"][dropped]
    doc["trajectories"]["stranger"] = [[1.0, 0.0, 0.0]] * 8
    code, out = _score(tmp_path, doc)
    assert code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "1 trajectories are for no scene this run plans" in text and "1 planned scenes have no trajectory" in text
    counts = json.loads((out / "summary.json").read_text())["submission"]
    assert counts["matched"] == len(doc["trajectories"]) - 1 and counts["missing"] == 1 and counts["unknown"] == 1
    assert counts["missing_examples"] == [dropped] and counts["unknown_examples"] == ["stranger"]


@pytest.mark.parametrize(
    "poses, fragment",
    [
        ([[True, False, True]] * 8, "real numbers (not booleans or strings)"),
        ([["1.0", "0", "0"]] * 8, "real numbers (not booleans or strings)"),
        ([[1e300, 0.0, 0.0]] * 8, "beyond 1000 m"),
        ([[0.0, 0.0]] * 8, "shape (8, 3)"),
        ("straight", "got str"),
    ],
)
def test_poses_that_are_not_plans_are_refused_naming_file_and_token(tmp_path, poses, fragment):
    path = tmp_path / "sub.json"
    path.write_text(json.dumps({"format": "evalkit.submission", "version": 1, "trajectories": {"tok": poses}}))
    with pytest.raises(SubmissionError, match=r"sub.json: trajectories\['tok'\]") as info:
        load_submission(path)
    assert fragment in str(info.value)


def test_a_token_given_twice_is_refused(tmp_path):
    path = tmp_path / "dup.json"
    pose = "[" + ",".join(["[0,0,0]"] * 8) + "]"
    path.write_text(f'{{"format": "evalkit.submission", "version": 1, "trajectories": {{"a": {pose}, "a": {pose}}}}}')
    with pytest.raises(SubmissionError, match="dup.json: key 'a' appears more than once"):
        load_submission(path)


def test_binary_files_and_pickles_that_are_not_dicts_name_the_file(tmp_path):
    binary = tmp_path / "sub.json"
    binary.write_bytes(bytes(range(256)))
    with pytest.raises(SubmissionError, match="sub.json: not UTF-8 text"):
        load_submission(binary)
    listed = tmp_path / "sub.pkl"
    listed.write_bytes(pickle.dumps([1, 2, 3]))
    with pytest.raises(SubmissionError, match="sub.pkl: expected NAVSIM's submission dict, found list"):
        load_submission(listed, trust_pickle=True)
    garbage = tmp_path / "garbage.pkl"
    garbage.write_bytes(b"\x80\x05garbage")
    with pytest.raises(SubmissionError, match="garbage.pkl: not a readable NAVSIM submission pickle"):
        load_submission(garbage, trust_pickle=True)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=2048), st.sampled_from([".json", ".parquet", ".pkl"]))
def test_arbitrary_submission_bytes_give_only_a_submission_error(tmp_path, data, suffix):
    path = tmp_path / f"any{suffix}"
    path.write_bytes(data)
    try:
        load_submission(path, trust_pickle=True)
    except SubmissionError:
        pass
