"""The ablation sweep's shipped results (``sweeps/results/geowam-ablation/CELL.tar.xz``) are the runs its cells
would play today: a change to a run's configuration hash or to navhard's generation makes an archive stale, and
`evalkit sweep sweeps/geowam_ablation.yaml` would then silently spend hours playing it again instead of reading it."""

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


def _summary(archive: Path) -> RunSummary:
    """The archive's summary.json through the one reader every command uses (the shipped files predate it)."""
    with tarfile.open(archive, mode="r:xz") as tar:
        return RunSummary.from_json(json.load(tar.extractfile("summary.json")), f"{archive.name}/summary.json")


def _shipped():
    sweep = load_sweep(SWEEP)
    return [(cell, shipped_archive(sweep, cell)) for cell in sweep.cells]


@pytest.mark.parametrize(
    "cell,archive", [(c, a) for c, a in _shipped() if a.is_file()], ids=lambda x: getattr(x, "name", "")
)
def test_each_shipped_cell_result_is_the_run_its_cell_would_play(cell, archive):
    summary = _summary(archive)
    assert summary.config_hash == cell.config.config_hash(), f"{archive.name}: stale configuration"
    assert summary.split_version == split_version(cell.config.split), f"{archive.name}: scored on an older navhard"
    assert summary.groups == 225 and summary.invalid_scenes == 0  # the full split, every scene scored


def test_every_cell_of_the_ablation_sweep_has_its_results_shipped():
    missing = [cell.name for cell, archive in _shipped() if not archive.is_file()]
    assert not missing, f"not shipped (run `evalkit sweep {SWEEP.name} --pack`): {missing}"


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
