"""The checkpoint shipped inside the package loads without unpickling anything and plans (its latency is measured
by ``bench/geowam.py``, not here)."""

import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.geowam.model import EGO_STATUS_DIM  # noqa: E402
from evalkit.agents.geowam.train import DEFAULT_CHECKPOINT, load_checkpoint  # noqa: E402


def test_shipped_checkpoint_loads_and_plans():
    weights = DEFAULT_CHECKPOINT.with_name(DEFAULT_CHECKPOINT.name + ".safetensors")
    assert weights.is_file(), f"the package should ship {weights}"
    assert weights.stat().st_size < 20e6
    model = load_checkpoint()
    with torch.no_grad():
        out = model(torch.rand(1, 3, 4, 3, 32, 64), torch.zeros(1, EGO_STATUS_DIM), decode_points=False)
    assert out["trajectory"].shape == (1, 8, 3) and torch.isfinite(out["trajectory"]).all()


def _shipped_variants():
    from evalkit.agents.geowam.variants import SHIPPED_VARIANTS

    return sorted(p.with_suffix("") for p in SHIPPED_VARIANTS.glob("*.safetensors"))


@pytest.mark.parametrize("stem", _shipped_variants(), ids=lambda p: p.name)
def test_each_shipped_ablation_checkpoint_is_the_training_its_name_says(stem):
    import json
    from dataclasses import asdict

    from evalkit.agents.geowam.configs import train_config

    name, _, seed = stem.name.rpartition("-seed")
    meta = json.loads(stem.with_suffix(".json").read_text())
    # what `evalkit train geowam --variant NAME --seed K --config ablation` trains, field for field
    assert meta["train"] == json.loads(json.dumps(asdict(train_config("ablation", variant=name, seed=int(seed)))))
    assert meta["weights_dtype"] == "float16" and stem.with_suffix(".safetensors").stat().st_size < 20e6
    model = load_checkpoint(stem)
    assert all(getattr(model.cfg, k) == v for k, v in meta["train"]["model"].items())
    status = torch.zeros(1, EGO_STATUS_DIM) if model.cfg.use_ego_status else None
    with torch.no_grad():
        out = model(torch.rand(1, model.cfg.history, model.cfg.views, 3, 32, 64), status, decode_points=False)
    assert torch.isfinite(out["trajectory"]).all()


def test_every_cell_of_the_ablation_sweep_has_its_checkpoint_shipped():
    # `evalkit sweep sweeps/geowam_ablation.yaml` should reproduce the table without training anything
    from pathlib import Path

    import yaml

    from evalkit.agents.geowam.variants import SHIPPED_VARIANTS

    sweep = yaml.safe_load((Path(__file__).parents[2] / "sweeps" / "geowam_ablation.yaml").read_text())
    cells = [(c["agent_params.variant"], c["agent_params.seed"]) for c in sweep["cells"] if "agent_params.seed" in c]
    assert len(cells) == 18 and len({v for v, _ in cells}) == 6
    missing = [f"{v}-seed{s}" for v, s in cells if not (SHIPPED_VARIANTS / f"{v}-seed{s}.safetensors").is_file()]
    assert not missing, f"not shipped: {missing}"
