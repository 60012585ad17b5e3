"""The checkpoint shipped inside the package loads without unpickling anything and plans (its latency is measured
by ``bench/geowam.py``, not here)."""

import pytest

torch = pytest.importorskip("torch")

from agents.geowam.model import EGO_STATUS_DIM  # noqa: E402
from agents.geowam.train import DEFAULT_CHECKPOINT, load_checkpoint  # noqa: E402


def test_shipped_checkpoint_loads_and_plans():
    weights = DEFAULT_CHECKPOINT.with_name(DEFAULT_CHECKPOINT.name + ".safetensors")
    assert weights.is_file(), f"the package should ship {weights}"
    assert weights.stat().st_size < 20e6
    model = load_checkpoint()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 4, 3, 32, 64), torch.zeros(1, EGO_STATUS_DIM), decode_points=False)
    assert out["trajectory"].shape == (1, 8, 3) and torch.isfinite(out["trajectory"]).all()
