import subprocess
import sys
from pathlib import Path

import pytest

from evalkit.agents.registry import AgentSpecError, parse_params, resolve_agent

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "lane_idm"


def test_built_ins_paths_and_bad_specs():
    assert resolve_agent("stop").name() == "stop"
    assert resolve_agent("evalkit.agents.baselines:ConstantVelocityAgent").name() == "constant-velocity"
    with pytest.raises(AgentSpecError, match="expected one of .*pdm-closed"):
        resolve_agent("no-such-agent")
    with pytest.raises(AgentSpecError, match="cannot import 'Nope'"):
        resolve_agent("evalkit.agents.baselines:Nope")
    with pytest.raises(AgentSpecError, match="bad parameters"):
        resolve_agent("stop", {"speed": 3})
    assert parse_params(["a=1", "b=0.5", "c=true", "d=x"]) == {"a": 1, "b": 0.5, "c": True, "d": "x"}


def test_an_old_form_spec_names_the_new_one():
    """Before 0.2 evalkit's agents were the top-level package ``agents``; a spec of that form is refused with the
    spec to write instead (pytest from the repository root could still import the bare folder, twice over)."""
    with pytest.raises(AgentSpecError, match="use 'evalkit.agents.baselines:ConstantVelocityAgent'"):
        resolve_agent("agents.baselines:ConstantVelocityAgent")
    with pytest.raises(AgentSpecError, match="use 'evalkit.agents.geowam.agent:GeoWAMAgent'"):
        resolve_agent("agents.geowam.agent:GeoWAMAgent")


def test_a_users_own_agents_package_still_resolves(tmp_path, monkeypatch):
    """Only paths naming evalkit's own modules are refused: a user's package that happens to be called ``agents``
    (the OpenAI Agents SDK's name) resolves as any other path."""
    pkg = tmp_path / "agents"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "mine.py").write_text(
        "class Planner:\n    def name(self):\n        return 'mine'\n"
        "    def compute_trajectory(self, agent_input):\n        return None\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delitem(sys.modules, "agents", raising=False)
    assert resolve_agent("agents.mine:Planner").name() == "mine"


def test_the_example_package_installed_is_an_agent_by_its_entry_point_name(tmp_path, monkeypatch):
    import shutil

    src, target = tmp_path / "lane_idm", tmp_path / "site"
    shutil.copytree(EXAMPLE, src)  # setuptools writes build/ and egg-info beside the sources
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "--target",
            str(target),
            str(src),
        ],
        check=True,
    )
    monkeypatch.syspath_prepend(str(target))
    agent = resolve_agent("lane-idm", {"headway_s": 2.0})
    assert agent.name() == "lane-idm" and agent.headway_s == 2.0


def test_the_example_plans_by_module_path(tiny_scene, monkeypatch):
    from evalkit.agents.base import agent_input_from_scene

    monkeypatch.syspath_prepend(str(EXAMPLE))
    agent = resolve_agent("lane_idm:LaneIDMPlanner")
    plan = agent.compute_trajectory(agent_input_from_scene(tiny_scene), tiny_scene)
    assert plan.poses.shape == (8, 3) and plan.poses[-1, 0] > 5.0  # it drives forward along its lane


@pytest.fixture
def tiny_scene(generated_dir, generated_rows):
    from evalkit.scenarios.schema import load_scene

    row = next(r for r in generated_rows if r["role"] == "single" and r["family"] == "highway_cruise")
    return load_scene(generated_dir / f"{row['token']}.json")
