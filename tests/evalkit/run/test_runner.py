import csv
import io
import json

import pytest

from evalkit.metrics.definition import METRIC_NAMES, METRIC_VERSION
from evalkit.results.tables import NAVSIM_COLUMNS
from evalkit.run.runner import RunConfig, RunDirError, run


def _run(tmp_path, name, **kw):
    cfg = RunConfig(split=kw.pop("split", "navhard-mini"), agent=kw.pop("agent", "constant-velocity"), **kw)
    return run(cfg, tmp_path / name), tmp_path / name


def test_end_to_end_two_stage_run_writes_every_result_file(tiny_navhard, tmp_path):
    summary, out = _run(tmp_path, "cv")
    for name in ("scores.parquet", "scores.csv", "summary.json", "leaderboard.md"):
        assert (out / name).is_file()
    assert summary.groups == 3 and summary.scenes == 3 * (2 + 2 * 2)
    assert summary.metric_version == METRIC_VERSION
    assert len(summary.config_hash) == 12 and summary.environment["packages"]["numpy"]
    assert 0.0 <= summary.score <= 1.0
    board = (out / "leaderboard.md").read_text()
    assert "| constant-velocity | S1 |" in board and "|  | S2 |" in board
    import pyarrow.parquet as pq

    table = pq.read_table(out / "scores.parquet")
    assert table.num_rows == summary.scenes
    for col in ("nc", "nc_step", "nc_object", "epdms", "latency_ms", "stage", "weight", "valid", "reason"):
        assert col in table.column_names


def test_navsim_csv_has_the_exact_columns_and_summary_rows(tiny_navhard, tmp_path):
    _, out = _run(tmp_path, "csv")
    rows = list(csv.reader(io.StringIO((out / "scores.csv").read_text())))
    names = [NAVSIM_COLUMNS[m] for m in METRIC_NAMES]
    assert rows[0] == [""] + ["token", "valid"] + [f"{n}_stage_one" for n in names] + [
        f"{n}_stage_two" for n in names
    ] + ["score"]
    assert [r[1] for r in rows[-3:]] == [
        "extended_pdm_score_stage_one",
        "extended_pdm_score_stage_two",
        "extended_pdm_score_combined",
    ]
    summary = json.loads((out / "summary.json").read_text())
    assert float(rows[-1][-1]) == pytest.approx(summary["epdms"])
    stage_one_row = rows[1]
    assert stage_one_row[3] != "" and stage_one_row[3 + len(names)] == ""  # stage-1 rows fill only _stage_one


def test_one_stage_csv(tiny_navhard, tmp_path):
    summary, out = _run(tmp_path, "one", split="navtest-mini", stages=1)
    rows = list(csv.reader(io.StringIO((out / "scores.csv").read_text())))
    assert rows[0] == ["", "token", "valid"] + [NAVSIM_COLUMNS[m] for m in METRIC_NAMES] + ["score"]
    assert rows[-1][1] == "average_all_frames" and len(rows) == 1 + 4 + 1
    assert "| Stage |" not in (out / "leaderboard.md").read_text()


def test_resumed_run_equals_an_uninterrupted_one_and_workers_do_not_matter(tiny_navhard, tmp_path, monkeypatch):
    _, full = _run(tmp_path, "full")
    _, two = _run(tmp_path, "two", workers=2)
    from evalkit.run.worker import Worker

    calls = {"n": 0}
    original = Worker.run_group

    def dies_after_one(self, gid):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt  # stands for a killed process after the first group
        return original(self, gid)

    monkeypatch.setattr(Worker, "run_group", dies_after_one)
    with pytest.raises(KeyboardInterrupt):
        _run(tmp_path, "resumed")
    monkeypatch.setattr(Worker, "run_group", original)
    with pytest.raises(RunDirError, match="--resume"):
        _run(tmp_path, "resumed")
    run(RunConfig(split="navhard-mini", agent="constant-velocity"), tmp_path / "resumed", resume=True)
    for other in (two, tmp_path / "resumed"):
        assert (other / "scores.csv").read_bytes() == (full / "scores.csv").read_bytes()
        assert (other / "leaderboard.md").read_bytes() == (full / "leaderboard.md").read_bytes()
        names = sorted(p.name for p in (full / "groups").iterdir())
        assert names == sorted(p.name for p in (other / "groups").iterdir())
        for name in names:  # identical per-scene records apart from the measured latencies
            a = json.loads((full / "groups" / name).read_text())
            b = json.loads((other / "groups" / name).read_text())
            for rec in a["records"] + b["records"]:
                rec.pop("latency_ms")
            assert a == b


def test_constant_velocity_scores_below_human(tiny_navhard, tmp_path):
    cv, _ = _run(tmp_path, "cv2")
    human, _ = _run(tmp_path, "human", agent="human")
    assert cv.score < human.score


class Exploding:
    def name(self):
        return "exploding"

    def compute_trajectory(self, agent_input, scene=None):
        raise RuntimeError("planner crashed")


class Sleepy:
    def name(self):
        return "sleepy"

    def compute_trajectory(self, agent_input, scene=None):
        import time

        time.sleep(5)


def test_a_raising_or_hanging_agent_marks_scenes_invalid_and_the_run_goes_on(tiny_navhard, tmp_path):
    summary, _ = _run(tmp_path, "boom", agent="tests.evalkit.run.test_runner:Exploding", stages=1, limit=1)
    assert summary.invalid_scenes == 2 and summary.score == 0.0
    assert any("planner crashed" in r for r in summary.invalid_reasons)
    summary, _ = _run(
        tmp_path, "slow", agent="tests.evalkit.run.test_runner:Sleepy", stages=1, limit=1, agent_timeout_s=0.2
    )
    assert summary.invalid_scenes == 2 and any("timed out" in r for r in summary.invalid_reasons)


def test_exact_mode_reports_beside_the_navsim_number(tiny_navhard, tmp_path):
    summary, out = _run(tmp_path, "exact", mode="exact", limit=2)
    navsim, _ = _run(tmp_path, "navsim", limit=2)
    assert summary.score == pytest.approx(navsim.score)  # the NAVSIM-style number is unchanged
    assert 0.0 <= summary.score_exact <= 1.0
    assert "Exact stage 2" in (out / "leaderboard.md").read_text()
    assert "exact-now" not in (out / "scores.csv").read_text()  # NAVSIM's CSV knows no exact rows
    import pyarrow.parquet as pq

    assert sum(pq.read_table(out / "scores.parquet").column("exact").to_pylist()) == 2 * 2


def test_evalkit_train_geowam_writes_a_checkpoint_and_rejects_bad_config_keys(tiny_navhard, tmp_path, capsys):
    pytest.importorskip("torch")
    from evalkit.cli import main

    bad = tmp_path / "bad.yaml"
    bad.write_text("stepz: 3\n")
    assert main(["train", "geowam", "--config", str(bad), "--split", "navtest-mini"]) == 2
    assert "unknown key(s) stepz" in capsys.readouterr().out
    good = tmp_path / "good.yaml"
    good.write_text("batch: 2\ngeometry_warmup_steps: 1\n")
    out = tmp_path / "ckpt"
    assert (
        main(["train", "geowam", "--config", str(good), "--steps", "2", "--split", "navtest-mini", "--out", str(out)])
        == 0
    )
    assert (tmp_path / "ckpt.safetensors").is_file() and (tmp_path / "ckpt.loss.jsonl").read_text().count("\n") == 2
    summary = run(
        RunConfig(agent="geowam", agent_params={"checkpoint": str(out)}, split="navhard-mini", stages=1, limit=1),
        tmp_path / "g",
    )
    assert summary.invalid_scenes == 0 and summary.agent == "geowam[ckpt]"  # named after its checkpoint


def test_a_run_whose_first_groups_all_fail_for_one_reason_stops_and_leaves_nothing_behind(tiny_navhard, tmp_path):
    from evalkit.run.runner import FAIL_FAST_GROUPS, AllInvalid

    out = tmp_path / "boom"
    cfg = RunConfig(
        agent="tests.evalkit.run.test_runner:Exploding", split="navhard-mini", stages=1, limit=FAIL_FAST_GROUPS + 1
    )
    with pytest.raises(
        AllInvalid, match=f"first {FAIL_FAST_GROUPS} groups is invalid: agent raised RuntimeError: planner crashed"
    ):
        run(cfg, out)
    assert not out.exists()  # the same command can run again once the agent is fixed


def test_a_failed_start_names_the_problem_and_writes_no_run_directory(tiny_navhard, tmp_path):
    from evalkit.run.planner_process import AgentError

    out = tmp_path / "missing"
    with pytest.raises(AgentError, match="unknown GeoWAM variant 'nope'"):
        run(RunConfig(agent="geowam", agent_params={"variant": "nope"}, split="navhard-mini", limit=1), out)
    assert not (out / "run.json").exists()
    with pytest.raises(ValueError, match="traffic: expected one of 'reactive', 'log', got 'idm'"):
        RunConfig(traffic="idm")
    with pytest.raises(ValueError, match="workers: expected an integer >= 1, got 0"):
        RunConfig(workers=0)


def test_an_all_invalid_two_stage_run_reports_unknown_sub_metrics_in_both_stages(tiny_navhard, tmp_path):
    import math

    summary = run(
        RunConfig(agent="tests.evalkit.run.test_runner:Exploding", split="navhard-mini", limit=1), tmp_path / "boom"
    )
    assert summary.score == 0.0 and summary.stage_one["epdms"] == 0.0 and summary.stage_two["epdms"] == 0.0
    assert math.isnan(summary.stage_one["nc"]) and math.isnan(summary.stage_two["nc"])  # "-" in both, not 0.0 in one
    table = (tmp_path / "boom" / "leaderboard.md").read_text().splitlines()
    assert table[2].split("|")[3].strip() == "-" and table[3].split("|")[3].strip() == "-"


def test_a_pdms_run_names_its_metric_in_every_output(tiny_navhard, tmp_path):
    summary, out = _run(tmp_path, "pdms", split="navtest-mini", stages=1, metric="pdms")
    from evalkit.metrics.definition import PDMS

    assert summary.metric == "pdms" and summary.metric_version == PDMS.version and "epdms" not in summary.to_json()
    assert summary.traffic == "log"  # NAVSIM v1 replayed the logs
    assert 0.0 <= summary.score <= 1.0 and set(summary.stage_one) == set(PDMS.names) | {"pdms"}
    rows = list(csv.reader(io.StringIO((out / "scores.csv").read_text())))
    assert rows[0] == ["", "token", "valid"] + [NAVSIM_COLUMNS[m] for m in PDMS.names] + ["score"]
    assert "comfort" in rows[0] and "history_comfort" not in rows[0]
    assert "| PDMS |" in (out / "leaderboard.md").read_text()
    assert json.loads((out / "run.json").read_text())["metric_version"] == PDMS.version
    from evalkit.results.rundir import RunDir

    record = RunDir(out).groups()[0].records[0]
    assert record.metric == "pdms" and set(record.values) == set(PDMS.names)
    epdms_summary, _ = _run(tmp_path, "epdms", split="navtest-mini", stages=1, traffic="log")
    assert epdms_summary.config_hash != summary.config_hash


def test_a_run_of_an_older_generation_of_its_split_is_never_resumed(tiny_navhard, tmp_path):
    from evalkit.scenarios.splits import split_version

    summary, out = _run(tmp_path, "old", split="navtest-mini", stages=1)
    assert summary.split_version == split_version("navtest-mini")
    meta = json.loads((out / "run.json").read_text())
    (out / "run.json").write_text(json.dumps(dict(meta, split_version="navtest-mini-0000000000")))
    cfg = RunConfig(split="navtest-mini", stages=1, agent="constant-velocity")
    with pytest.raises(RunDirError, match="was scored on navtest-mini-0000000000, but navtest-mini is now"):
        run(cfg, out, resume=True)
    (out / "run.json").write_text(json.dumps({k: v for k, v in meta.items() if k != "split_version"}))
    with pytest.raises(RunDirError, match="was scored on an unrecorded split version"):  # from before runs recorded it
        run(cfg, out, resume=True)
    # nor one scored under another version of its metric (CLS r3 -> r4 moved every drive's EP): a sweep plays it again
    (out / "run.json").write_text(json.dumps(dict(meta, metric_version="epdms-navsim-v2.2-r1")))
    with pytest.raises(RunDirError, match=f"was scored under epdms-navsim-v2.2-r1, but epdms is now {METRIC_VERSION}"):
        run(cfg, out, resume=True)
    from evalkit.analysis.sweep.join import cell_done
    from evalkit.results.rundir import RunDir

    assert RunDir(out).stale_for(cfg) == f"scored under epdms-navsim-v2.2-r1, not {METRIC_VERSION}"
    assert not cell_done(out, cfg)
    (out / "run.json").write_text(json.dumps(meta))
    assert RunDir(out).stale_for(cfg) is None and cell_done(out, cfg)
