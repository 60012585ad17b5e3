"""The checkpoint shipped inside the package loads without unpickling anything and plans fast on one core."""

import time

import pytest

torch = pytest.importorskip("torch")

from agents.geowam.train import DEFAULT_CHECKPOINT, load_checkpoint  # noqa: E402


def test_shipped_checkpoint_loads_and_plans_well_under_100_ms_on_one_core():
    weights = DEFAULT_CHECKPOINT.with_name(DEFAULT_CHECKPOINT.name + ".safetensors")
    assert weights.is_file(), f"the package should ship {weights}"
    assert weights.stat().st_size < 20e6
    model = load_checkpoint()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        images = torch.rand(1, 3, 4, 3, 32, 64)
        with torch.no_grad():
            model(images, decode_points=False)
            start = time.perf_counter()
            for _ in range(5):
                out = model(images, decode_points=False)
            per_plan = (time.perf_counter() - start) / 5
    finally:
        torch.set_num_threads(threads)
    assert out["trajectory"].shape == (1, 8, 3) and torch.isfinite(out["trajectory"]).all()
    assert per_plan < 0.1
