"""Damaged configurations and a hostile file system: a clear error before any work, and a directory that resumes.

(The faulty planners and damaged scenes are in test_faults.py; damaged submissions in test_submissions.py.)
"""

from __future__ import annotations

import errno
import json

import pytest

from evalkit.cli import main
from evalkit.results.rundir import RunDir, RunDirError
from evalkit.run.runner import RunConfig, run


@pytest.mark.parametrize(
    "text, message",
    [
        ("steps: abc\n", "steps: expected an integer >= 1, got 'abc'"),
        ("steps: -5\n", "steps: expected an integer >= 1, got -5"),
        ("lr: .nan\n", "lr: expected a finite number > 0, got nan"),
        ("warmup_fraction: 2\n", "warmup_fraction: expected a finite number >= 0 and <= 1, got 2"),
        ("batch: [1]\n", "batch: expected an integer >= 1, got [1]"),
        ("model: 3\n", "model: expected a mapping of GeoWAMConfig fields"),
        ("steps: [\n", "not valid YAML"),
    ],
)
def test_a_bad_training_config_is_refused_before_any_work(tmp_path, capsys, text, message):
    pytest.importorskip("torch")
    path = tmp_path / "train.yaml"
    path.write_text(text)
    assert (
        main(["train", "geowam", "--config", str(path), "--split", "navtest-mini", "--out", str(tmp_path / "ck")]) == 2
    )
    out = " ".join(capsys.readouterr().out.split())
    assert message in out and str(path) in out
    assert not list(tmp_path.glob("ck*"))


def test_a_bad_step_count_on_the_command_line_is_refused(capsys):
    pytest.importorskip("torch")
    assert main(["train", "ego-mlp", "--steps", "-5"]) == 2
    assert "steps: expected an integer >= 1, got -5" in capsys.readouterr().out


def _disk_full_after(monkeypatch, writes: int):
    """Every atomic write after the first ``writes`` fails as a full disk does, leaving its temporary behind."""
    import evalkit.core.files as files

    real = files.atomic_write
    count = {"n": 0}

    def full(path, data):
        count["n"] += 1
        if count["n"] > writes:
            tmp = path.with_name(f".{path.name}{files.TMP_MARK}999-1")
            tmp.write_bytes(data[: len(data) // 2])  # what a writer killed half-way leaves
            raise OSError(errno.ENOSPC, "No space left on device", str(tmp))
        real(path, data)

    for module in (
        "evalkit.results.rundir",
        "evalkit.run.runner",
        "evalkit.results.tables",
        "evalkit.agents.submission",
    ):
        monkeypatch.setattr(f"{module}.atomic_write", full, raising=False)
    return count


def test_a_full_disk_is_one_clear_error_and_resume_finishes_the_run(tiny_navhard, tmp_path, capsys, monkeypatch):
    clean = tmp_path / "clean"
    run(RunConfig(agent="constant-velocity", split="navhard-mini"), clean)
    out = tmp_path / "full"
    argv = ["run", "--agent", "constant-velocity", "--split", "navhard-mini", "--out", str(out)]
    with monkeypatch.context() as m:
        _disk_full_after(m, writes=2)  # run.json and the first group fit; the second group does not
        assert main(argv) == 2
    text = " ".join(capsys.readouterr().out.split())
    assert text.count("error:") == 1 and "No space left on device" in text and "--resume" in text
    assert "Traceback" not in text
    assert not (out / "summary.json").exists()  # not a directory that looks finished
    assert list(out.rglob(".*.tmp*"))  # the half-written temporary a full disk leaves ...
    assert main(argv + ["--resume"]) == 0
    assert not list(out.rglob(".*"))  # ... is removed by the resume, and no lock is left
    for name in ("scores.csv", "leaderboard.md", "trajectories.json"):
        assert (out / name).read_bytes() == (clean / name).read_bytes(), name


def test_the_summary_is_written_last(tiny_navhard, tmp_path, monkeypatch):
    out = tmp_path / "late"
    written = []
    import evalkit.core.files as files

    real = files.atomic_write
    monkeypatch.setattr("evalkit.results.rundir.atomic_write", lambda p, d: (written.append(p.name), real(p, d)))
    monkeypatch.setattr("evalkit.run.runner.atomic_write", lambda p, d: (written.append(p.name), real(p, d)))
    run(RunConfig(agent="constant-velocity", split="navhard-mini", limit=1), out)
    assert written[-1] == "summary.json"


def test_a_second_writer_of_one_run_directory_is_refused(tiny_navhard, tmp_path):
    import fcntl

    out = tmp_path / "locked"
    run_dir = RunDir(out)
    with run_dir.locked():
        with pytest.raises(RunDirError, match="another evalkit process is writing this run directory"):
            with RunDir(out).locked():
                pass
        with open(out / ".lock") as fh:  # the lock is the kernel's: held here, free once the holder is gone
            with pytest.raises(BlockingIOError):
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
    with RunDir(out).locked():
        pass


def test_a_changed_planner_budget_resumes_and_re_flags_the_calls(tiny_navhard, tmp_path):
    out = tmp_path / "budget"
    cfg = RunConfig(agent="constant-velocity", split="navhard-mini", limit=1)
    first = run(cfg, out)
    assert first.over_budget_calls == 0
    (out / "summary.json").unlink()
    again = run(
        RunConfig(agent="constant-velocity", split="navhard-mini", limit=1, planner_budget_ms=1e-9), out, resume=True
    )
    assert again.config_hash == first.config_hash and again.over_budget_calls == again.scenes
    assert again.score == first.score
    rows = json.loads((out / "summary.json").read_text())
    assert rows["config"]["planner_budget_ms"] == 1e-9
