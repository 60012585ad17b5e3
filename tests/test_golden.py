"""The baselines' pinned scores on the mini splits (``tests/golden``). A change that moves any of them fails here
unless the metric, generator or baselines version is bumped, CHANGELOG.md says why, and
``python -m tests.golden.update`` has rewritten the pins."""

import json
import math
from pathlib import Path

import pytest

from tests.golden import AGENTS, GOLDEN_FILE, SPLITS, TOLERANCE, run_baselines, versions

CHANGELOG = Path(__file__).resolve().parents[1] / "CHANGELOG.md"


def _flat(doc, prefix=""):
    for key, value in sorted(doc.items()):
        if isinstance(value, dict):
            yield from _flat(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


def test_the_pins_belong_to_the_current_definitions_and_the_changelog_explains_them():
    golden = json.loads(GOLDEN_FILE.read_text())
    now = versions()
    for key, value in now.items():
        assert golden[key] == value, (
            f"{GOLDEN_FILE.name} was pinned under {key} {golden[key]!r}, the code is {value!r}: "
            "rerun `python -m tests.golden.update` and explain the change in CHANGELOG.md"
        )
        assert value in CHANGELOG.read_text(), f"CHANGELOG.md has no entry for {key} {value!r}"
    assert set(golden["scores"]) == set(SPLITS) and all(set(v) == set(AGENTS) for v in golden["scores"].values())


@pytest.mark.slow
def test_the_baselines_still_score_exactly_what_is_pinned(tmp_path):
    golden = json.loads(GOLDEN_FILE.read_text())["scores"]
    fresh = run_baselines(tmp_path)
    moved = []
    for split in SPLITS:
        for agent in AGENTS:
            for key, pinned in _flat(golden[split][agent]):
                value = dict(_flat(fresh[split][agent]))[key]
                same = (
                    (math.isnan(pinned) and math.isnan(value))
                    if isinstance(pinned, float) and math.isnan(pinned)
                    else abs(value - pinned) <= TOLERANCE
                )
                if not same:
                    moved.append(f"{split} {agent} {key}: pinned {pinned}, now {value}")
    assert not moved, (
        "scores moved (bump the metric/generator/baselines version, explain it in CHANGELOG.md, rerun "
        "`python -m tests.golden.update`):\n" + "\n".join(moved)
    )
