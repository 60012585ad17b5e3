"""The shipped sweeps' results (``sweeps/results/SWEEP/CELL.tar.xz``: the GeoWAM ablation and the planner population)
are the runs their cells would play today: a change to a run's configuration hash or to navhard's generation makes an
archive stale, and `evalkit sweep` would then silently spend hours playing it again instead of reading it."""

import json
import re
import statistics
import tarfile
from pathlib import Path

import pytest

from evalkit.analysis.sweep import load_sweep, shipped_archive
from evalkit.results.runfiles import RunSummary
from evalkit.scenarios.splits import split_version

ROOT = Path(__file__).parents[3]
SWEEP = ROOT / "sweeps" / "geowam_ablation.yaml"
POPULATION = ROOT / "sweeps" / "planner_population.yaml"
SHIPPED_SWEEPS = (SWEEP, POPULATION)
COMPLETE_SWEEPS = (SWEEP,)
"""The sweeps every cell of which is shipped. The population joins when its cells are played again under
``baselines-r2`` / ``cls-evalkit-r4`` (PDM-Closed's fix withdrew its PDM-Closed and closed-loop cells)."""
POPULATION_MAX_BYTES = 30 * 2**20


def _summary(archive: Path) -> RunSummary:
    """The archive's summary.json through the one reader every command uses (the shipped files predate it)."""
    with tarfile.open(archive, mode="r:xz") as tar:
        return RunSummary.from_json(json.load(tar.extractfile("summary.json")), f"{archive.name}/summary.json")


def _shipped(path: Path = SWEEP):
    sweep = load_sweep(path)
    return [(cell, shipped_archive(sweep, cell)) for cell in sweep.cells]


@pytest.mark.parametrize(
    "cell,archive",
    [(c, a) for path in SHIPPED_SWEEPS for c, a in _shipped(path) if a.is_file()],
    ids=lambda x: getattr(x, "name", ""),
)
def test_each_shipped_cell_result_is_the_run_its_cell_would_play(cell, archive):
    summary = _summary(archive)
    assert summary.config_hash == cell.config.config_hash(), f"{archive.name}: stale configuration"
    assert summary.split_version == split_version(cell.config.split), f"{archive.name}: scored on an older navhard"
    assert summary.groups == 225 and summary.invalid_scenes == 0  # the full split, every scene scored


@pytest.mark.parametrize("path", COMPLETE_SWEEPS, ids=lambda p: p.stem)
def test_every_cell_of_a_shipped_sweep_has_its_results_shipped(path):
    missing = [cell.name for cell, archive in _shipped(path) if not archive.is_file()]
    assert not missing, f"not shipped (run `evalkit sweep {path.name} --pack`): {missing}"


def test_the_planner_population_is_large_spans_every_family_and_ships_light():
    """Issue 34: at least 30 planners, each pseudo-simulated and driven closed-loop on the full navhard, from every
    family the leave-one-family-out R^2 holds out; shipped as tables only, 30 MB at most for the whole sweep."""
    from evalkit.analysis.agreement import planner_family, planner_label

    sweep = load_sweep(POPULATION)
    modes = {}
    for cell in sweep.cells:
        label = planner_label(cell.config.agent, cell.config.agent_params)
        modes.setdefault(label, set()).add(cell.config.mode.value)
    assert len(modes) >= 30 and all(m == {"navsim", "closed-loop"} for m in modes.values())
    families = {planner_family(label.split("(")[0]) for label in modes}
    assert families == {"pdm", "simple", "log", "learned"}
    assert sweep.pack == "tables"
    size = sum(archive.stat().st_size for _, archive in _shipped(POPULATION) if archive.is_file())
    assert size <= POPULATION_MAX_BYTES, f"{size / 2**20:.1f} MB shipped"


def test_the_documented_ablation_table_is_what_the_shipped_cells_hold():
    """Each variant's row of the ablation table in docs/geowam.md (EPDMS per seed, mean and SD over the seeds) and the
    shipped model's row, against the summaries in the archives: a re-run that moves a cell must also move the docs."""
    readme = (ROOT / "docs" / "geowam.md").read_text()
    per_variant = {}
    for cell, archive in _shipped():
        variant = cell.config.agent_params.get("variant")
        if variant is not None and archive.is_file():
            per_variant.setdefault(variant, {})[cell.config.agent_params.get("seed")] = 100 * _summary(archive).score
    assert len(per_variant) == 7, sorted(per_variant)  # six variants and the shipped model
    shipped = re.search(r"^\| shipped `geowam`[^|]*\| ([\d.]+) \|", readme, re.M)
    assert shipped and shipped.group(1) == f"{per_variant.pop('geowam')[None]:.1f}"
    for variant, by_seed in per_variant.items():
        row = re.search(rf"^\| `{re.escape(variant)}`[^|]*\| ([\d. /]+) \| ([\d.]+) \(([\d.]+)\) \|", readme, re.M)
        assert row, f"docs/geowam.md: no ablation row for `{variant}`"
        scores = [by_seed[k] for k in sorted(by_seed)]
        assert row.group(1) == " / ".join(f"{x:.1f}" for x in scores), variant
        assert (row.group(2), row.group(3)) == (f"{statistics.mean(scores):.1f}", f"{statistics.stdev(scores):.1f}"), (
            variant
        )
