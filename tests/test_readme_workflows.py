"""The workflows and examples of the README and the documentation pages, run as written (on the tests' small
navhard-mini), and the shape of the documentation itself."""

import re
import shlex
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from evalkit.cli import main

ROOT = Path(__file__).resolve().parents[1]


DOCUMENTS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def marked_block(kind: str, name: str, language: str) -> tuple[Path, str]:
    """The one code block after ``<!-- KIND: NAME -->`` in the README or a docs page, and where it is."""
    found = [
        (path, m.group(1))
        for path in DOCUMENTS
        for m in re.finditer(rf"<!-- {kind}: {re.escape(name)} -->\s*```{language}\n(.*?)```", path.read_text(), re.S)
    ]
    assert len(found) == 1, f"expected one {kind} block {name!r} in the README and docs/, found {len(found)}"
    return found[0]


def workflow(name: str) -> list[list[str]]:
    """The ``evalkit`` command lines of the block after ``<!-- workflow: NAME -->``."""
    _, block = marked_block("workflow", name, "bash")
    lines = [shlex.split(line) for line in block.splitlines() if line.strip()]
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


def test_scene_from_arrays_example_runs_and_says_what_the_docs_say(capsys):
    path, block = marked_block("example", "scene-from-arrays", "python")
    exec(compile(block, f"{path.name}:scene-from-arrays", "exec"), {})
    out = capsys.readouterr().out
    assert "keep going: EPDMS 0.000" in out and "'nc': 0.0" in out and "'tlc': 0.0" in out
    assert "brake: EPDMS 1.000" in out


def test_the_readme_planner_runs_as_written():
    """The README's own-planner example is a planner: called as a run calls it, it plans what constant velocity does."""
    from evalkit.agents.base import agent_input_from_scene, call_agent
    from evalkit.agents.baselines import ConstantVelocityAgent
    from evalkit.scenarios.schema import load_scene
    from evalkit.scenarios.splits import ensure_split, read_manifest, scored_rows

    text = (ROOT / "README.md").read_text()
    block = re.search(r"## Evaluating your own planner.*?```python\n(.*?)```", text, re.S).group(1)
    namespace: dict = {}
    exec(compile(block, "README.md:own-planner", "exec"), namespace)
    directory = ensure_split("navhard-mini")
    scene = load_scene(directory / f"{scored_rows(read_manifest(directory))[0]['token']}.json")
    agent_input = agent_input_from_scene(scene)
    plan = call_agent(namespace["KeepSpeed"](), agent_input, scene)
    assert plan.poses == pytest.approx(ConstantVelocityAgent().compute_trajectory(agent_input).poses)
    assert plan.poses[-1, 0] > 1.0  # the scene's ego moves: not a vacuous equality of two zero plans


def test_the_readme_is_short_and_points_at_every_page():
    readme = (ROOT / "README.md").read_text()
    assert len(readme.splitlines()) <= 250
    pages = sorted(p.name for p in (ROOT / "docs").glob("*.md") if p.name != "index.md")
    assert [p for p in pages if f"(docs/{p})" not in readme] == []


def test_the_metrics_page_spells_out_every_sub_metric():
    """Each of the nine sub-metrics has its row (role, values, NAVSIM's code, evalkit's function) and its paragraph,
    and the page states the formulas of EPDMS, PDMS, the two-stage score and CLS."""
    from evalkit.metrics.definition import EPDMS

    page = (ROOT / "docs" / "metrics.md").read_text()
    for name in EPDMS.names:
        role = "multiplier" if name in EPDMS.multipliers else f"weight {EPDMS.weights[name]:g}"
        row = re.search(rf"^\| {name.upper()} \| {role} \|.*\| `evalkit\.metrics\.[a-z_.]+` \|$", page, re.M)
        assert row, f"docs/metrics.md: no table row for {name.upper()} ({role})"
        assert f"**{name.upper()}, " in page, f"docs/metrics.md: no paragraph for {name.upper()}"
    for formula in (
        "EPDMS = NC · DAC · DDC · TLC · (5 EP + 5 TTC + 2 LK + 2 HC + 2 EC) / 16",
        "PDMS = NC · DAC · (5 EP + 5 TTC + 2 C) / 12",
        "S_g = ½",
        "CLS = NC · DAC · DDC · TLC · MP · (5 EP + 5 TTC + 2 LK + 2 HC) / 14",
    ):
        assert formula in page


def test_every_function_the_metrics_page_names_exists():
    import importlib

    page = (ROOT / "docs" / "metrics.md").read_text()
    names = set(re.findall(r"`(evalkit\.metrics\.[a-z_]+\.[a-z_]+)`", page))
    assert len(names) >= 9
    for dotted in sorted(names):
        module, _, attr = dotted.rpartition(".")
        assert callable(getattr(importlib.import_module(module), attr)), dotted


def test_the_code_cites_sections_the_specification_has():
    """Every ``docs/spec.md §N`` in the code names a section of docs/spec.md (§10.N: the N-th confirmed behaviour)."""
    spec = (ROOT / "docs" / "spec.md").read_text()
    sections = set(re.findall(r"^#{2,3} (\d+(?:\.\d+)?)\.? ", spec, re.M))
    behaviours = spec[spec.index("## 10. ") :]
    sections |= {f"10.{n}" for n in re.findall(r"^(\d+)\. ", behaviours, re.M)}
    cited = set()
    for path in ROOT.rglob("*.py"):
        if any(part.startswith(".") for part in path.relative_to(ROOT).parts):
            continue
        for ref in re.findall(r"docs/spec\.md``? §([\d.]+(?:-[\d.]+)?)", path.read_text()):
            for part in ref.rstrip(".").split("-"):
                cited.add(part)
    assert cited and not sorted(cited - sections), sorted(cited - sections)
