"""Imported splits: ``evalkit scenarios import`` makes a split every command takes by name, versioned by its files
and converter, that an interrupted or partly bad import never corrupts."""

import json
import shutil

import numpy as np
import pytest

from evalkit.cli import main
from evalkit.config import RunConfig
from evalkit.results.runfiles import RunMeta
from evalkit.run.runner import run
from evalkit.scenarios import imported
from evalkit.scenarios.imported import ImportOptions, SplitImportError, import_split, imported_split
from evalkit.scenarios.recorded.commonroad import read_scenario
from evalkit.scenarios.splits import ensure_split, read_manifest, split_version
from tests.scenarios.recorded.fixtures import write_av2, write_av2_sensor, write_commonroad


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("EVALKIT_CACHE", str(tmp_path / "cache"))
    return tmp_path / "cache"


def test_import_then_run_by_name(cache, tmp_path, capsys):
    source = write_av2(tmp_path / "av2")
    assert main(["scenarios", "import", "av2", str(source), "--split", "my-av2"]) == 0
    assert "my-av2: 10 scene files from 1 logs" in capsys.readouterr().out
    directory = ensure_split("my-av2")
    doc = read_manifest(directory)
    assert doc["config"]["kind"] == "one_stage" and len(doc["scenes"]) == 10 and doc["skipped"] == []
    assert split_version("my-av2") == directory.name and directory.parent == cache / "scenarios" / "imported"
    summary = run(RunConfig(agent="human", split="my-av2", stages=1), tmp_path / "runs" / "human")
    assert summary.invalid_scenes == 0 and summary.groups == 5 and summary.split_version == directory.name
    # the summary and the leaderboard say what the source lacked (no lights: TLC is 1)
    assert "no traffic lights in the source: TLC is 1" in summary.extra["source_notes"]
    assert "no traffic lights in the source" in (tmp_path / "runs" / "human" / "leaderboard.md").read_text()
    assert main(["scenarios", "list", "--split", "my-av2"]) == 0
    assert "imported from av2; 5 scored frames of 1 logs" in capsys.readouterr().out


def test_a_run_on_recorded_logs_records_its_traffic_rules_and_one_under_older_rules_is_not_resumed(cache, tmp_path):
    """The recorded traffic's rules move an imported split's scores without changing its scenes (issue 34's r3 moved
    EP in a sensor log), so a run records them beside the split version, and a run under other rules is not taken
    for the current one."""
    from evalkit.core.traffic import RECORDED_RULES_VERSION
    from evalkit.results.rundir import RunDirError

    import_split("cr", ImportOptions("commonroad"), [write_commonroad(tmp_path / "cr" / "a.xml")])
    cfg = RunConfig(agent="constant-velocity", split="cr", stages=1, limit=1)
    out = tmp_path / "runs" / "cv"
    summary = run(cfg, out)
    meta = json.loads((out / "run.json").read_text())
    assert meta["traffic_rules_version"] == summary.extra["traffic_rules_version"] == RECORDED_RULES_VERSION
    assert run(cfg, out, resume=True).score == summary.score  # the same rules: resumed (nothing left to play)
    (out / "run.json").write_text(json.dumps(dict(meta, traffic_rules_version="recorded-traffic-r2")))
    with pytest.raises(
        RunDirError, match=f"with recorded-traffic-r2 traffic, but cr is now .* {RECORDED_RULES_VERSION}"
    ):
        run(cfg, out, resume=True)
    # a built-in split has no recorded traffic: nothing is written (its traffic is NAVSIM's IDM, under the metric)
    assert "traffic_rules_version" not in RunMeta.of(RunConfig(split="navhard")).to_json()


def test_the_version_follows_the_files(cache, tmp_path):
    source = write_commonroad(tmp_path / "cr" / "a.xml")
    first = import_split("cr", ImportOptions("commonroad"), [source])
    again = import_split("cr", ImportOptions("commonroad"), [source])
    assert again["directory"] == first["directory"]  # nothing new: the same split
    source.write_text(source.read_text().replace("13.89", "12.5"))
    changed = import_split("cr", ImportOptions("commonroad"), [source])
    assert (
        changed["split_version"] != first["split_version"] and imported_split("cr")["directory"] == changed["directory"]
    )
    other = import_split("cr", ImportOptions("commonroad", stride_s=0.5), [source])
    assert other["split_version"] != changed["split_version"] and other["scenes"] > changed["scenes"]


def test_a_bad_file_is_recorded_and_the_import_goes_on(cache, tmp_path):
    write_commonroad(tmp_path / "cr" / "good.xml")
    (tmp_path / "cr" / "bad.xml").write_text("<commonRoad")
    done = import_split("mixed", ImportOptions("commonroad"), [tmp_path / "cr"])
    assert done["logs"] == 1 and len(done["skipped"]) == 1
    assert done["skipped"][0]["file"].endswith("bad.xml") and "not a readable XML file" in done["skipped"][0]["reason"]
    (tmp_path / "cr" / "good.xml").unlink()
    with pytest.raises(SplitImportError, match="nothing imported from 1 source"):
        import_split("only-bad", ImportOptions("commonroad"), [tmp_path / "cr"])
    assert imported_split("only-bad") is None


def test_an_interrupted_import_leaves_no_split_and_the_next_one_finishes(cache, tmp_path, monkeypatch):
    source = write_av2(tmp_path / "av2")
    real_save, calls = imported.save_scene, {"n": 0}

    def dying(scene, directory):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real_save(scene, directory)

    monkeypatch.setattr(imported, "save_scene", dying)
    with pytest.raises(KeyboardInterrupt):
        import_split("cut", ImportOptions("av2"), [source])
    assert imported_split("cut") is None
    with pytest.raises(ValueError, match="unknown split 'cut'"):
        ensure_split("cut")
    monkeypatch.setattr(imported, "save_scene", real_save)
    done = import_split("cut", ImportOptions("av2"), [source])
    assert done["scenes"] == 10 and not list((cache / "scenarios" / "imported").glob(".*partial"))


def test_bad_requests_are_refused_with_the_reason(cache, tmp_path, capsys):
    source = write_av2(tmp_path / "av2")
    with pytest.raises(SplitImportError, match="'navhard' is a built-in split"):
        import_split("navhard", ImportOptions("av2"), [source])
    with pytest.raises(SplitImportError, match="no such file or folder"):
        import_split("x", ImportOptions("av2"), [tmp_path / "missing"])
    with pytest.raises(SplitImportError, match="source: expected one of av2, av2-sensor, commonroad"):
        ImportOptions("waymo")
    assert main(["scenarios", "import", "commonroad", str(tmp_path / "av2"), "--split", "y"]) == 2
    assert "no CommonRoad scenario" in capsys.readouterr().out
    shutil.rmtree(tmp_path / "av2")
    assert json.loads(json.dumps(imported.imported_names())) == []


def test_a_sensor_log_imports_from_its_folder(cache, tmp_path):
    logs = tmp_path / "sensor"
    write_av2_sensor(logs / "log-a")
    write_av2_sensor(logs / "log-b", seconds=5.0)  # too short for a frame: recorded, not fatal
    done = import_split("sensor", ImportOptions("av2-sensor"), [logs])
    assert done["logs"] == 1 and done["scenes"] == 2 * 4  # frames at 2, 3, 4, 5 s: each needs 4 s after it in 9.9 s
    assert (
        done["skipped"] and done["skipped"][0]["file"].endswith("log-b") and "no frame" in done["skipped"][0]["reason"]
    )


def test_two_stage_groups_from_a_log(cache, tmp_path):
    """A group wherever 10 s of log follow the frame's -2 s: its original, its predecessor and follow-up pairs
    rolled out from plans around the logged driver's; a two-stage run plays it."""
    source = write_av2(tmp_path / "av2")
    done = import_split("two", ImportOptions("av2", stages=2), [source])
    doc = read_manifest(ensure_split("two"))
    assert doc["config"]["kind"] == "two_stage"
    (original,) = [row for row in doc["scenes"] if row["role"] == "original"]  # 110 steps: only the frame at 2 s
    assert 1 <= len(original["followups"]) <= 20 and done["scenes"] == 2 + 2 * len(original["followups"])
    roles = sorted({row["role"] for row in doc["scenes"]})
    assert roles == ["original", "previous", "synthetic_now", "synthetic_prev"]
    summary = run(RunConfig(agent="human", split="two", stages=2), tmp_path / "runs" / "two")
    assert summary.invalid_scenes == 0 and summary.groups == 1 and summary.stage_two is not None


def test_an_imported_split_drives_closed_loop_in_its_logs(cache, tmp_path):
    source = write_commonroad(tmp_path / "cr" / "a.xml")
    import_split("cr-cl", ImportOptions("commonroad"), [source])
    out = tmp_path / "runs" / "cl"
    summary = run(RunConfig(agent="human", split="cr-cl", stages=1, mode="closed-loop"), out)
    closed = summary.extra["closed_loop"]
    assert summary.invalid_scenes == 0 and closed["worlds"] == {"recorded": summary.groups}
    assert closed["drives_capped_by_log"] == summary.groups  # a 10 s log: no 15 s drive fits
    group = json.loads(next((out / "groups").glob("*.json")).read_text())
    drive = group["drive"]
    assert drive["horizon_capped_by_log"] and drive["horizon_s"] < 15.0 and drive["world"] == "recorded"
    assert len(drive["poses"]) == round(drive["horizon_s"] / 0.1) + 1
    # the human replays the logged driver: the drive ends where the log does, within the tracker's error
    log_end = read_scenario(source)[0].ego_pose[-1]
    assert np.hypot(*(np.array(drive["poses"][-1][:2]) - log_end[:2])) < 1.0
