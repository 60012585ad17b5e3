"""Pinned ("golden") scores of the baselines on the mini splits.

``python -m tests.golden.update`` reruns them and rewrites ``scores.json``. Do that only together with a bump of
``evalkit.metrics.definition.METRIC_VERSION`` (or PDMS's version), ``evalkit.scenarios.splits.GENERATOR_VERSION`` or
``evalkit.agents.baselines.BASELINES_VERSION`` (a baseline plans differently) and a CHANGELOG.md entry that says why
the numbers moved; ``tests/test_golden.py`` enforces all three.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

GOLDEN_FILE = Path(__file__).resolve().parent / "scores.json"
AGENTS = ("constant-velocity", "human", "pdm-closed", "ego-mlp", "stop")
SPLITS = {
    "navtest-mini": ("navtest-mini", 1, "epdms"),
    "navhard-mini": ("navhard-mini", 2, "epdms"),
    "navtest-mini-pdms": ("navtest-mini", 1, "pdms"),
}
"""Pinned entry -> (split, stages, metric); PDMS is pinned where NAVSIM v1 reported it, one stage."""
TOLERANCE = 1e-5
"""Scores are in [0, 1]. This absorbs float drift across machines and numeric libraries: last-bit BLAS differences
(the ego-mlp), and a 3.8e-6 move of navhard-mini's stage-2 EP, the same for every agent (so in PDM-Closed's reference
progress, which EP divides by), seen on a new machine with numpy 2.4.6 / scipy 1.17.1 and unchanged code. A real
change of the metric or the scenes moves a mini split's mean by 1e-3 or more (one scene of ~100 flipping)."""


def versions() -> dict:
    from evalkit.agents.baselines import BASELINES_VERSION
    from evalkit.metrics.definition import METRIC_VERSION, PDMS
    from evalkit.scenarios.splits import GENERATOR_VERSION

    return {
        "baselines_version": BASELINES_VERSION,
        "metric_version": METRIC_VERSION,
        "pdms_metric_version": PDMS.version,
        "generator_version": GENERATOR_VERSION,
    }


def pinned_numbers(summary) -> dict:
    """What is pinned of one run (a RunSummary): its score (EPDMS or PDMS), and every sub-metric of each stage."""
    doc = {summary.metric: summary.score, "invalid_scenes": summary.invalid_scenes, "stage_one": summary.stage_one}
    if summary.stage_two:
        doc["stage_two"] = summary.stage_two
    return doc


def run_baselines(out: Path | None = None) -> dict:
    from evalkit.run.runner import RunConfig, run

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(out or tmp)
        return {
            key: {
                agent: pinned_numbers(
                    run(RunConfig(agent=agent, split=split, stages=stages, metric=metric), root / f"{key}-{agent}")
                )
                for agent in AGENTS
            }
            for key, (split, stages, metric) in SPLITS.items()
        }
