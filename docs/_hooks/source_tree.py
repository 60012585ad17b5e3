"""MkDocs hook: the Python sources laid out as the installed package, for mkdocstrings.

The folders metrics/, scenarios/ and agents/ are installed as evalkit.metrics, evalkit.scenarios and evalkit.agents
(pyproject's package-dir); griffe reads sources by their folder layout (and resolves links), so it is given a copy
of the ``.py`` files in that layout, ``.docs-src/evalkit/``, rebuilt on every build and ignored by git.
"""

import shutil
from pathlib import Path

from mkdocs.plugins import event_priority

ROOT = Path(__file__).resolve().parents[2]
TREE = ROOT / ".docs-src"
MAPPED = {"metrics": "metrics", "scenarios": "scenarios", "agents": "agents"}


@event_priority(100)  # before mkdocstrings reads its paths, which drops a folder that does not exist yet
def on_config(config, **kwargs):
    shutil.rmtree(TREE, ignore_errors=True)
    sources = {
        TREE / "evalkit": ROOT / "evalkit",
        **{TREE / "evalkit" / name: ROOT / folder for name, folder in MAPPED.items()},
    }
    for target, source in sources.items():
        for path in source.rglob("*.py"):
            copy = target / path.relative_to(source)
            copy.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(path, copy)
    return config
