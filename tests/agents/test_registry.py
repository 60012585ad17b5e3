import subprocess
import sys

import pytest

from agents.registry import AgentSpecError, parse_params, resolve_agent

PLANNER = '''
import numpy as np
from evalkit.core.types import Trajectory


class TinyPlanner:
    def __init__(self, speed_mps=5.0):
        self.speed_mps = float(speed_mps)

    def name(self):
        return "tiny-planner"

    def compute_trajectory(self, agent_input, scene=None):
        k = np.arange(1, 9)
        return Trajectory(np.column_stack([0.5 * k * self.speed_mps, np.zeros(8), np.zeros(8)]))
'''
PYPROJECT = '''
[build-system]
requires = ["setuptools>=61"]
build-backend = "setuptools.build_meta"

[project]
name = "tiny-planner"
version = "0.1"

[project.entry-points."evalkit.agents"]
tiny-planner = "tiny_planner:TinyPlanner"
'''


def test_built_ins_paths_and_bad_specs():
    assert resolve_agent("stop").name() == "stop"
    assert resolve_agent("agents.baselines:ConstantVelocityAgent").name() == "constant-velocity"
    with pytest.raises(AgentSpecError, match="expected one of .*pdm-closed"):
        resolve_agent("no-such-agent")
    with pytest.raises(AgentSpecError, match="cannot import 'Nope'"):
        resolve_agent("agents.baselines:Nope")
    with pytest.raises(AgentSpecError, match="bad parameters"):
        resolve_agent("stop", {"speed": 3})
    assert parse_params(["a=1", "b=0.5", "c=true", "d=x"]) == {"a": 1, "b": 0.5, "c": True, "d": "x"}


def test_an_installed_package_is_an_agent_by_its_entry_point_name(tmp_path, monkeypatch):
    src = tmp_path / "src"
    src.mkdir()
    (src / "tiny_planner.py").write_text(PLANNER)
    (src / "pyproject.toml").write_text(PYPROJECT)
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--no-build-isolation", "--no-index",
                    "--target", str(target), str(src)], check=True)
    monkeypatch.syspath_prepend(str(target))
    agent = resolve_agent("tiny-planner", {"speed_mps": 2.0})
    assert agent.name() == "tiny-planner" and agent.compute_trajectory(None).poses[-1, 0] == pytest.approx(8.0)
