"""The ablation sweep's shipped results (``sweeps/results/geowam-ablation/CELL.tar.xz``) are the runs its cells
would play today: a change to a run's configuration hash or to navhard's generation makes an archive stale, and
`evalkit sweep sweeps/geowam_ablation.yaml` would then silently spend hours playing it again instead of reading it."""

import json
import tarfile
from pathlib import Path

import pytest

from evalkit.sweep import load_sweep, shipped_archive
from scenarios.splits import split_version

SWEEP = Path(__file__).parents[2] / "sweeps" / "geowam_ablation.yaml"


def _summary(archive: Path) -> dict:
    with tarfile.open(archive, mode="r:xz") as tar:
        return json.load(tar.extractfile("summary.json"))


def _shipped():
    sweep = load_sweep(SWEEP)
    return [(cell, shipped_archive(sweep, cell)) for cell in sweep.cells]


@pytest.mark.parametrize("cell,archive", [(c, a) for c, a in _shipped() if a.is_file()], ids=lambda x: getattr(x, "name", ""))
def test_each_shipped_cell_result_is_the_run_its_cell_would_play(cell, archive):
    summary = _summary(archive)
    assert summary["config_hash"] == cell.config.config_hash(), f"{archive.name}: stale configuration"
    assert summary["split_version"] == split_version(cell.config.split), f"{archive.name}: scored on an older navhard"
    assert summary["groups"] == 225 and summary["invalid_scenes"] == 0  # the full split, every scene scored

