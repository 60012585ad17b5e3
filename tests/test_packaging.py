"""One installed namespace: the distribution installs ``evalkit`` and nothing else at top level, and the folders
metrics/, scenarios/, agents/ are importable only as evalkit.metrics, evalkit.scenarios, evalkit.agents (from the
editable install these tests run in, and from a wheel)."""

import importlib.metadata
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
SOURCE = {
    "evalkit": "evalkit",
    "metrics": "evalkit.metrics",
    "scenarios": "evalkit.scenarios",
    "agents": "evalkit.agents",
}


def test_the_installed_distribution_has_one_top_level_name():
    dist = importlib.metadata.distribution("evalkit")
    assert dist.read_text("top_level.txt").split() == ["evalkit"]


def test_the_package_dir_maps_the_three_folders_into_the_namespace():
    assert PYPROJECT["tool"]["setuptools"]["package-dir"] == {package: folder for folder, package in SOURCE.items()}


def test_every_source_package_is_listed():
    """A new subpackage left out of pyproject's list would be missing from the wheel (editable installs still find
    it, so only this catches it)."""
    found = set()
    for folder, package in SOURCE.items():
        for init in (ROOT / folder).rglob("__init__.py"):
            parts = init.parent.relative_to(ROOT / folder).parts
            found.add(".".join([package, *parts]))
    assert sorted(PYPROJECT["tool"]["setuptools"]["packages"]) == sorted(found)


def test_importing_evalkit_packages_never_loads_a_bare_top_level_one():
    code = (
        "import sys, evalkit.metrics.api, evalkit.scenarios.splits, evalkit.agents.registry, evalkit.cli; "
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('metrics', 'scenarios', 'agents')))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True).stdout
    assert out.strip() == "[]"


def test_a_wheel_holds_only_evalkit_and_imports_from_elsewhere(tmp_path):
    import shutil

    source = tmp_path / "source"  # setuptools builds in the source tree's build/: never in the repository's
    source.mkdir()
    for name in ("pyproject.toml", "README.md", *SOURCE):
        copy = shutil.copytree if (ROOT / name).is_dir() else shutil.copy2
        copy(
            ROOT / name,
            source / name,
            **({"ignore": shutil.ignore_patterns("__pycache__")} if (ROOT / name).is_dir() else {}),
        )
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "-q",
            "--no-deps",
            "--no-build-isolation",
            "--no-index",
            "-w",
            str(tmp_path / "wheel"),
            str(source),
        ],
        check=True,
        cwd=tmp_path,
    )
    (wheel,) = (tmp_path / "wheel").glob("evalkit-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names} == {"evalkit", next(n.split("/")[0] for n in names if ".dist-info/" in n)}
    for member in (
        "evalkit/metrics/api.py",
        "evalkit/scenarios/generators/families.py",
        "evalkit/sim/protocol.py",
        "evalkit/agents/checkpoints/ego-mlp.safetensors",
        "evalkit/agents/geowam/configs/m64.yaml",
        "evalkit/agents/geowam/checkpoints/geowam-m64.safetensors",
    ):
        assert member in names, member
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    code = (
        "import sys; sys.path.insert(0, sys.argv[1]); import evalkit.metrics.api as api, evalkit.agents.registry as r; "
        "print(api.__file__.startswith(sys.argv[1]), r.resolve_agent('stop').name())"
    )
    # -P and an empty directory: the repository's folders are not on the path
    out = subprocess.run(
        [sys.executable, "-P", "-c", code, str(site)],
        capture_output=True,
        text=True,
        cwd=tmp_path,
        check=True,
        env={"PATH": "", "PYTHONNOUSERSITE": "1"},
    ).stdout
    assert out.split() == ["True", "stop"]
