"""The typed run files: one writer and one reader of run.json and summary.json, the on-disk format unchanged (a
run written today, a run from before the files were typed, a shipped archive), errors that name the file and the
field, and the one comparability rule."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from evalkit.config import RunConfig
from evalkit.results.archive import unpack
from evalkit.results.rundir import RunDir, RunDirError
from evalkit.results.runfiles import RunFileError, RunMeta, RunSummary, comparability
from evalkit.run.runner import run

ROOT = Path(__file__).resolve().parents[3]
SHIPPED = ROOT / "sweeps" / "results" / "geowam-ablation" / "agent-constant-velocity.tar.xz"

OLD_SUMMARY = {  # as the first runner wrote it: no metric, no epdms_exact, no split_version
    "agent": "constant-velocity",
    "split": "navhard-mini",
    "stages": 2,
    "traffic": "reactive",
    "epdms": 0.25,
    "stage_one": {"nc": 1.0, "epdms": 0.5},
    "stage_two": {"nc": 1.0, "epdms": 0.2},
    "groups": 3,
    "scenes": 18,
    "valid_scenes": 18,
    "invalid_scenes": 0,
    "invalid_reasons": [],
    "metric_version": "epdms-navsim-v2.2",
    "config": {"agent": "constant-velocity", "split": "navhard-mini"},
    "config_hash": "abcdef012345",
    "environment": {"commit": "x"},
    "wall_time_s": 3.5,
    "planner_latency_ms": {"p50": 0.1},
    "over_budget_calls": 0,
}


def test_a_run_writes_what_the_reader_reads_back_byte_for_byte(tiny_navhard, tmp_path):
    summary = run(RunConfig(agent="constant-velocity", split="navhard-mini", limit=1), tmp_path / "cv")
    on_disk = json.loads((tmp_path / "cv" / "summary.json").read_text())
    assert RunDir(tmp_path / "cv").summary() == summary
    assert summary.to_json() == on_disk  # the same keys, in the order runs always wrote them
    assert list(on_disk)[:6] == ["agent", "split", "stages", "traffic", "metric", "epdms"]
    meta = RunDir(tmp_path / "cv").meta()
    assert meta == RunMeta.of(RunConfig(agent="constant-velocity", split="navhard-mini", limit=1))
    assert meta.to_json() == json.loads((tmp_path / "cv" / "run.json").read_text())
    assert list(meta.to_json()) == ["config", "config_hash", "metric_version", "split_version"]
    assert meta.config_hash == summary.config_hash and meta.run_config().limit == 1


def test_a_summary_from_before_the_typed_files_loads():
    s = RunSummary.from_json(OLD_SUMMARY, "old/summary.json")
    assert (s.metric, s.score, s.score_exact, s.split_version) == ("epdms", 0.25, None, None)
    assert s.stage_two["epdms"] == 0.2 and s.extra == {}
    assert s.definition.name == "epdms"


def test_entries_a_run_adds_survive_the_round_trip():
    doc = dict(
        OLD_SUMMARY,
        metric="cls",
        cls=0.4,
        cls_exact=None,
        split_version="navhard-mini-1",
        epdms_windowed=0.6,
        closed_loop={"planner_calls": 60},
    )
    del doc["epdms"]
    s = RunSummary.from_json(doc)
    assert s.score == 0.4 and s.extra == {"epdms_windowed": 0.6, "closed_loop": {"planner_calls": 60}}
    assert s.to_json() == doc


def test_a_shipped_archive_loads_through_the_same_reader(tmp_path):
    run_dir = unpack(SHIPPED, tmp_path / "cell")
    meta, summary = run_dir.meta(), run_dir.summary()
    assert meta.config_hash == summary.config_hash and summary.agent == "constant-velocity"
    assert summary.groups == 225 and 0.0 < summary.score < 1.0


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.pop("agent"), "old/summary.json: no field 'agent' (expected the agent's name)"),
        (
            lambda d: d.update(epdms="high"),
            "old/summary.json: field 'epdms' is 'high'; expected the run's epdms, a number",
        ),
        (lambda d: d.update(stages=True), "old/summary.json: field 'stages' is True; expected 1 or 2"),
        (lambda d: d.update(config=[1]), "old/summary.json: field 'config' is [1]; expected the run's configuration"),
    ],
)
def test_a_malformed_summary_names_the_file_and_the_field(edit, message):
    doc = json.loads(json.dumps(OLD_SUMMARY))
    edit(doc)
    with pytest.raises(RunFileError, match=message.replace("(", r"\(").replace(")", r"\)").replace("[", r"\[")):
        RunSummary.from_json(doc, "old/summary.json")


def test_a_run_directory_with_a_broken_run_json_says_which(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps({"config": {}, "config_hash": 7, "metric_version": "v"}))
    with pytest.raises(RunDirError, match=r"run.json: field 'config_hash' is 7; expected the configuration hash"):
        RunDir(tmp_path).meta()
    (tmp_path / "run.json").write_text("[]")
    with pytest.raises(RunDirError, match="run.json: expected a JSON object, got list"):
        RunDir(tmp_path).meta()


def test_comparability_is_one_rule():
    base = RunSummary.from_json(OLD_SUMMARY)
    assert comparability(base, base).hard == () and comparability(base, base).noted == ()
    other_split = replace(base, split="navtest-mini")
    assert comparability(base, other_split, "a", "b").hard == (
        "split differs: a has 'navhard-mini', b has 'navtest-mini'",
    )
    regenerated = replace(base, split_version="navhard-mini-2"), replace(base, split_version="navhard-mini-3")
    assert comparability(*regenerated, "a", "b").hard == (
        "split_version differs: a was scored on navhard-mini-2, b on navhard-mini-3",
    )
    assert comparability(base, regenerated[0]).hard == ()  # one run predates split versions: nothing to compare
    log = replace(base, config=dict(base.config, traffic="log"))
    assert comparability(base, log, "a", "b") == comparability(base, log, "a", "b")
    assert comparability(base, log, "a", "b").noted == ("traffic differs: None in a, 'log' in b",)
    assert (
        comparability(base, replace(base, metric_version="epdms-navsim-v2.2-r2"))
        .hard[0]
        .startswith("metric_version differs")
    )
