"""Imports only point down the layers of the brief: evalkit.core (1) <- scenarios, metrics, agents (2) <- the rest of
evalkit (3). Checked on the source (every import statement, top-level or inside a function)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = {
    "evalkit/core": ("evalkit.core",),
    "scenarios": ("evalkit.core", "scenarios"),
    "metrics": ("evalkit.core", "metrics"),
    "agents": ("evalkit.core", "metrics", "agents"),
}
OURS = ("evalkit", "scenarios", "metrics", "agents")
SIDEWAYS = {"scenarios/curation.py": ("metrics.api",)}
"""The one sideways import besides agents' use of metrics: curation is scoring (CV and the human), and must score
exactly as a run does."""


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module


@pytest.mark.parametrize("folder", sorted(ALLOWED))
def test_imports_point_down(folder):
    bad = []
    for path in sorted((ROOT / folder).rglob("*.py")):
        for name in _imports(path):
            allowed = ALLOWED[folder] + SIDEWAYS.get(str(path.relative_to(ROOT)), ())
            if name.split(".")[0] in OURS and not any(name == a or name.startswith(a + ".") for a in allowed):
                bad.append(f"{path.relative_to(ROOT)} imports {name}")
    assert not bad, "\n".join(bad)


def test_importing_the_core_imports_nothing_of_the_app():
    import subprocess
    import sys

    code = ("import sys, evalkit.core.constants, evalkit.core.scene, evalkit.core.tracker, evalkit.core.sensors.camera; "
            "ours = sorted(m for m in sys.modules if m.split('.')[0] in ('evalkit', 'scenarios', 'metrics', 'agents') "
            "and not (m == 'evalkit' or m.startswith('evalkit.core'))); "
            "print(ours, 'gymnasium' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout.strip()
    assert out == "[] False", out
