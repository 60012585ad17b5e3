"""Imports only point down the layers, checked on the source (every import statement, top-level or inside a
function):

    core -> scenarios, metrics, agents, navsim_compat -> config -> results -> viz -> sim -> (env, closed_loop_env)
    -> run -> analysis -> commands -> cli

A module may import its own unit, any unit on a lower floor, and the few sideways imports named in SIDEWAYS.
The source folders metrics/, scenarios/ and agents/ are the packages evalkit.metrics, evalkit.scenarios and
evalkit.agents (pyproject's package-dir)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCE = {
    "evalkit": "evalkit",
    "metrics": "evalkit.metrics",
    "scenarios": "evalkit.scenarios",
    "agents": "evalkit.agents",
}
"""Source folder -> the package it is installed as."""
FLOORS = [
    ("evalkit", "evalkit.core"),
    ("evalkit.scenarios", "evalkit.metrics", "evalkit.agents", "evalkit.navsim_compat"),
    ("evalkit.config",),
    ("evalkit.results",),
    ("evalkit.viz",),
    ("evalkit.sim",),
    ("evalkit.env", "evalkit.closed_loop_env"),
    ("evalkit.run",),
    ("evalkit.analysis",),
    ("evalkit.commands",),
    ("evalkit.cli",),
]
"""The units of each floor, lowest first. ``evalkit`` alone is the package's ``__init__`` (its version, nothing
imported); ``evalkit.env`` and ``evalkit.closed_loop_env`` are the public entry points re-exporting the
environments."""
SIDEWAYS = {
    "evalkit.agents": ("evalkit.metrics",),  # agents may plan with the metrics (PDM-Closed)
    "evalkit.navsim_compat": ("evalkit.agents",),  # NAVSIM's agent interface is built on evalkit's
    "evalkit.scenarios.curation": ("evalkit.metrics.api",),  # curation scores CV and the human exactly as a run does
}
UNITS = {unit: floor for floor, units in enumerate(FLOORS) for unit in units}
BARE = ("metrics", "scenarios", "agents")
"""Top-level names never imported: they are not installed (pytest from the repository root would still find them)."""


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def unit_of(module: str) -> str:
    return max((u for u in UNITS if _under(module, u)), key=len)


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts[1:]) if rel.parts[-1] != "__init__" else list(rel.parts[1:-1])
    return ".".join([SOURCE[rel.parts[0]], *parts])


def _imports(path: Path):
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            yield node.module
            if node.module == "evalkit":  # from evalkit import cli: the unit is the imported name
                yield from (f"evalkit.{a.name}" for a in node.names if f"evalkit.{a.name}" in UNITS)


def _sources():
    for folder in SOURCE:
        yield from sorted((ROOT / folder).rglob("*.py"))


def upward_imports(path: Path) -> list[str]:
    own = module_name(path)
    unit = unit_of(own)
    allowed = SIDEWAYS.get(unit, ()) + SIDEWAYS.get(own, ())
    bad = []
    for name in _imports(path):
        if not _under(name, "evalkit"):
            continue
        target = unit_of(name)
        if target == unit or UNITS[target] < UNITS[unit] or any(_under(name, a) for a in allowed):
            continue
        bad.append(
            f"{path.relative_to(ROOT)} ({unit}, floor {UNITS[unit]}) imports {name} ({target}, floor {UNITS[target]})"
        )
    return bad


@pytest.mark.parametrize("folder", sorted(SOURCE))
def test_imports_point_down(folder):
    bad = [b for path in sorted((ROOT / folder).rglob("*.py")) for b in upward_imports(path)]
    assert not bad, "\n".join(bad)


def test_every_module_sits_in_a_unit():
    """A module directly in evalkit/ is the package, config, the CLI or a public entry point; the rest of the app
    lives in the stage subpackages."""
    loose = [p.name for p in (ROOT / "evalkit").glob("*.py")]
    assert sorted(loose) == sorted(
        ["__init__.py", "cli.py", "config.py", "env.py", "closed_loop_env.py", "navsim_compat.py"]
    )
    for path in _sources():
        unit_of(module_name(path))  # ValueError (max of nothing) names no unit


def test_the_check_catches_an_upward_import(tmp_path, monkeypatch):
    """The layer check fails on a new upward import (core importing the run loop, metrics importing a scenario)."""
    fake_root = tmp_path
    (fake_root / "evalkit" / "core").mkdir(parents=True)
    (fake_root / "metrics").mkdir()
    (fake_root / "evalkit" / "core" / "bad.py").write_text("def f():\n    from evalkit.run.runner import run\n")
    (fake_root / "metrics" / "bad.py").write_text(
        "import evalkit.scenarios.splits\nfrom evalkit.core import constants\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake_root)
    assert upward_imports(fake_root / "evalkit" / "core" / "bad.py") == [
        "evalkit/core/bad.py (evalkit.core, floor 0) imports evalkit.run.runner (evalkit.run, floor 7)"
    ]
    assert upward_imports(fake_root / "metrics" / "bad.py") == [
        "metrics/bad.py (evalkit.metrics, floor 1) imports evalkit.scenarios.splits (evalkit.scenarios, floor 1)"
    ]


def _bare_references(path: Path) -> list[str]:
    """Imports of a bare metrics / scenarios / agents, and the same names passed as strings to import_module,
    __import__ or mock.patch."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module]
        elif (
            isinstance(node, ast.Call)
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            func = node.func
            called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", "")
            if called in ("import_module", "__import__", "patch", "find_spec"):
                names = [node.args[0].value]
        found += [f"{path.relative_to(ROOT)}:{node.lineno} {n}" for n in names if n.split(".")[0] in BARE]
    return found


def test_no_bare_top_level_imports():
    files = [
        p
        for p in ROOT.rglob("*.py")
        if not any(part.startswith(".") or part in ("build", "dist") for part in p.relative_to(ROOT).parts)
    ]
    bad = [b for path in sorted(files) for b in _bare_references(path)]
    assert not bad, "import these as evalkit.metrics / evalkit.scenarios / evalkit.agents:\n" + "\n".join(bad)


def test_the_bare_import_check_catches_one(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "x.py").write_text(
        "import metrics.api\nfrom agents import base\nimport evalkit.scenarios\nmock.patch('scenarios.splits.SPLITS')\n"
    )
    assert _bare_references(tmp_path / "x.py") == [
        "x.py:1 metrics.api",
        "x.py:2 agents",
        "x.py:4 scenarios.splits.SPLITS",
    ]


def test_importing_the_core_imports_nothing_of_the_app():
    code = (
        "import sys, evalkit.core.constants, evalkit.core.scene, evalkit.core.tracker, evalkit.core.sensors.camera; "
        "ours = sorted(m for m in sys.modules if m.split('.')[0] in ('evalkit', 'scenarios', 'metrics', 'agents') "
        "and not (m == 'evalkit' or m.startswith('evalkit.core'))); "
        "print(ours, 'gymnasium' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True
    ).stdout.strip()
    assert out == "[] False", out
