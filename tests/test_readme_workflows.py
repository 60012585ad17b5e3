"""The README's three workflows, run command by command as written (on the tests' small navhard-mini)."""

import re
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from evalkit.cli import main

ROOT = Path(__file__).resolve().parents[1]


def workflow(name: str) -> list[list[str]]:
    """The ``evalkit`` command lines of the README's block after ``<!-- workflow: NAME -->``."""
    text = (ROOT / "README.md").read_text()
    match = re.search(rf"<!-- workflow: {re.escape(name)} -->\s*```bash\n(.*?)```", text, re.S)
    assert match, f"README.md has no workflow block {name!r}"
    lines = [shlex.split(line) for line in match.group(1).splitlines() if line.strip()]
    assert lines and all(argv[0] == "evalkit" for argv in lines)
    return [argv[1:] for argv in lines]


@pytest.fixture()
def in_project_copy(tiny_navhard, tmp_path, monkeypatch):
    """Run from a scratch directory that sees the project's sweep files, so relative paths resolve as in a checkout."""
    (tmp_path / "sweeps").symlink_to(ROOT / "sweeps")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_leaderboard_workflow(in_project_copy, capsys):
    for argv in workflow("leaderboard"):
        assert main(argv) == 0, argv
    board = capsys.readouterr().out
    assert board.index("| pdm-closed |") < board.index("| constant-velocity |")  # ranked by EPDMS


def test_regression_gate_workflow(in_project_copy, capsys):
    *runs, gate = workflow("regression-gate")
    for argv in runs:
        assert main(argv) == 0, argv
    code = main(gate)
    suite = ET.fromstring((in_project_copy / "runs" / "gate" / "compare.xml").read_text())
    assert code == int(suite.get("failures"))  # exit 1 exactly when the gate trips
    assert (in_project_copy / "runs" / "gate" / "compare.md").read_text().startswith("# constant-velocity")


def test_ablation_sweep_workflow(in_project_copy, capsys):
    quick, ablation = workflow("ablation-sweep")
    assert main(quick + ["--limit", "1"]) == 0
    assert (in_project_copy / "runs" / "sweeps" / "traffic-and-filter" / "cells.parquet").is_file()
    capsys.readouterr()
    assert main(ablation + ["--dry-run"]) == 0  # the full ablation trains for hours; its expansion is checked here
    out = capsys.readouterr().out
    assert "24 cells" in out and out.count("setup: evalkit train geowam") == 18  # 6 variants x 3 seeds


def test_scene_from_arrays_example_runs_and_says_what_the_readme_says(capsys):
    text = (ROOT / "README.md").read_text()
    match = re.search(r"<!-- example: scene-from-arrays -->\s*```python\n(.*?)```", text, re.S)
    assert match, "README.md has no scene-from-arrays example"
    exec(compile(match.group(1), "README.md:scene-from-arrays", "exec"), {})
    out = capsys.readouterr().out
    assert "keep going: EPDMS 0.000" in out and "'nc': 0.0" in out and "'tlc': 0.0" in out
    assert "brake: EPDMS 1.000" in out
