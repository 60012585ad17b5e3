import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.geowam.clips import build_dataset  # noqa: E402
from evalkit.agents.geowam.train import CheckpointError, TrainConfig, load_checkpoint, train  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402


@pytest.fixture(scope="module")
def tiny_data(generated_dir, generated_rows, tmp_path_factory):
    paths = [generated_dir / f"{r['token']}.json" for r in generated_rows if r["role"] == "single"][:3]
    cache = tmp_path_factory.mktemp("geowam") / "clips.npz"
    data = build_dataset(paths, load_scene, cache)
    again = build_dataset(paths, load_scene, cache)  # the second call reads the cache
    assert np.array_equal(data["images"], again["images"])
    return data


def test_clips_render_the_same_in_parallel_and_with_moving_objects_only_where_asked(
    generated_dir, generated_rows, tiny_data
):
    paths = [generated_dir / f"{r['token']}.json" for r in generated_rows if r["role"] == "single"][:3]
    parallel = build_dataset(paths, load_scene, workers=2)
    assert all(np.array_equal(parallel[k], tiny_data[k]) for k in tiny_data)
    from evalkit.agents.geowam.augment import with_moving_objects

    singles = [generated_dir / f"{r['token']}.json" for r in generated_rows if r["role"] == "single"]
    sparse = [
        p for p in singles if with_moving_objects(load_scene(p)).agents.num_agents > load_scene(p).agents.num_agents
    ][:2]
    plain, moving = build_dataset(sparse, load_scene), build_dataset(sparse, load_scene, moving_objects=True, workers=2)
    assert np.array_equal(moving["trajectory"], plain["trajectory"])  # the planning targets are the log's
    objects = lambda d: float(((d["points"][..., 2] > 0.03) & d["valid"]).mean())
    assert objects(moving) > objects(plain)  # the added vehicles are in view


def test_clips_hold_every_target(tiny_data):
    assert tiny_data["images"].shape == (3, 11, 4, 32, 64, 3)
    assert tiny_data["points"].shape == (3, 11, 4, 32, 64, 3) and tiny_data["valid"].mean() > 0.3
    assert tiny_data["trajectory"].shape == (3, 8, 3) and tiny_data["relative_pose"].shape == (3, 2, 3)
    status = tiny_data["ego_status"]
    assert status.shape == (3, 8) and np.allclose(status[:, 4:].sum(axis=1), 1.0)  # one-hot command
    assert np.all(status[:, 0] > 0)  # these scenes drive forward: positive longitudinal speed


@pytest.mark.parametrize(
    "model",
    [
        {"future_target": "rgb"},
        {"history": 1, "views": 1, "use_ego_status": False},
        {"use_future_geometry": False},
        {"stop_gradient": False, "history": 2},
        {"future_residual": False},
    ],
)
def test_every_variant_trains(tiny_data, tmp_path, model):
    cfg = TrainConfig(steps=2, batch=2, geometry_warmup_steps=1, model=model)
    metrics = train(tiny_data, cfg, tmp_path / "ckpt")
    assert np.isfinite(metrics["final"]["total"])
    assert ("rgb_future" in metrics["final"]) == (model.get("future_target") == "rgb")
    assert ("distill" in metrics["final"]) == (
        model.get("future_target", "geometry") == "geometry" and model.get("use_future_geometry", True)
    )
    assert load_checkpoint(tmp_path / "ckpt").cfg.history == model.get("history", 3)


def test_a_few_training_steps_write_a_checkpoint_that_loads_and_plans(tiny_data, tmp_path):
    cfg = TrainConfig(steps=3, batch=2, geometry_warmup_steps=1)
    metrics = train(tiny_data, cfg, tmp_path / "ckpt")
    assert np.isfinite(metrics["final"]["total"])
    meta = json.loads((tmp_path / "ckpt.json").read_text())
    assert meta["model"]["dim"] == 64 and meta["train"]["steps"] == 3
    assert (tmp_path / "ckpt.safetensors").stat().st_size < 20e6
    model = load_checkpoint(tmp_path / "ckpt")
    images = torch.from_numpy(tiny_data["images"][:1, :3]).float().div(255).permute(0, 1, 2, 5, 3, 4)
    status = torch.from_numpy(tiny_data["ego_status"][:1])
    assert model(images, status, decode_points=False)["trajectory"].shape == (1, 8, 3)


def test_missing_or_incompatible_checkpoints_say_how_to_train(tmp_path):
    with pytest.raises(CheckpointError, match="evalkit train geowam"):
        load_checkpoint(tmp_path / "nope")
    (tmp_path / "bad.safetensors").write_bytes(b"")
    (tmp_path / "bad.json").write_text(json.dumps({"format": "other", "version": 1}))
    with pytest.raises(CheckpointError, match="expected 'evalkit.geowam-checkpoint'"):
        load_checkpoint(tmp_path / "bad")


def test_variants_resolve_to_their_own_checkpoint_and_say_how_to_train_a_missing_one(tmp_path, monkeypatch):
    from evalkit.agents.geowam import variants
    from evalkit.agents.geowam.agent import GeoWAMAgent
    from evalkit.agents.geowam.train import DEFAULT_CHECKPOINT
    from evalkit.agents.geowam.variants import resolve_checkpoint, variant_overrides

    monkeypatch.setenv("EVALKIT_CACHE", str(tmp_path))
    monkeypatch.setattr(variants, "SHIPPED_VARIANTS", tmp_path / "shipped")  # the package ships the ablation's
    assert resolve_checkpoint() == DEFAULT_CHECKPOINT
    assert resolve_checkpoint(variant="no-future") == tmp_path / "geowam" / "no-future"
    assert resolve_checkpoint(variant="no-future", seed=2) == tmp_path / "geowam" / "no-future-seed2"
    with pytest.raises(ValueError, match="pass variant=NAME with it"):
        resolve_checkpoint(seed=1)
    assert variant_overrides("front-view") == {"views": 1}
    with pytest.raises(ValueError, match="unknown GeoWAM variant 'bogus'"):
        resolve_checkpoint(variant="bogus")
    with pytest.raises(CheckpointError, match="evalkit train geowam --variant no-future`"):
        GeoWAMAgent(variant="no-future")
    with pytest.raises(CheckpointError, match="evalkit train geowam --variant no-future --seed 1`"):
        GeoWAMAgent(variant="no-future", seed=1)
    agent = GeoWAMAgent()
    assert agent.name() == "geowam" and agent.sensor_config().history_frames == 3


def test_a_variant_checkpoint_sets_what_the_agent_asks_the_environment_for(tiny_data, tmp_path):
    from evalkit.agents.geowam.agent import GeoWAMAgent

    train(tiny_data, TrainConfig(steps=1, batch=2, model={"views": 1, "history": 2}), tmp_path / "front")
    agent = GeoWAMAgent(checkpoint=str(tmp_path / "front"))
    assert agent.sensor_config().cameras == ("cam0",) and agent.sensor_config().history_frames == 2


def test_a_shipped_variant_checkpoint_is_preferred_to_training_one(tmp_path, monkeypatch, tiny_data):
    import evalkit.agents.geowam.variants as variants

    monkeypatch.setenv("EVALKIT_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(variants, "SHIPPED_VARIANTS", tmp_path / "shipped")
    assert variants.resolve_checkpoint(variant="full", seed=1) == tmp_path / "cache" / "geowam" / "full-seed1"
    train(tiny_data, TrainConfig(steps=1, batch=2), tmp_path / "shipped" / "full-seed1")
    assert variants.resolve_checkpoint(variant="full", seed=1) == tmp_path / "shipped" / "full-seed1"
    assert variants.resolve_checkpoint(variant="full", seed=2) == tmp_path / "cache" / "geowam" / "full-seed2"


def test_an_interrupted_training_resumes_to_the_same_weights_as_an_uninterrupted_one(tiny_data, tmp_path):
    cfg = TrainConfig(steps=5, batch=2, geometry_warmup_steps=2, checkpoint_every=2)
    train(tiny_data, cfg, tmp_path / "straight")

    def killed_after_three(step, total, row):
        if step == 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        train(tiny_data, cfg, tmp_path / "stopped", progress=killed_after_three)
    assert (tmp_path / "stopped.state.json").is_file() and not (tmp_path / "stopped.safetensors").exists()
    assert json.loads((tmp_path / "stopped.state.json").read_text())["step"] == 3
    metrics = train(tiny_data, cfg, tmp_path / "stopped")
    assert metrics["resumed_at"] == 3 and not (tmp_path / "stopped.state.json").exists()
    a, b = load_checkpoint(tmp_path / "straight").state_dict(), load_checkpoint(tmp_path / "stopped").state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    rows = [json.loads(line) for line in (tmp_path / "stopped.loss.jsonl").read_text().splitlines()]
    assert [r["step"] for r in rows] == [0, 1, 2, 3, 4]
    assert rows == [json.loads(line) for line in (tmp_path / "straight.loss.jsonl").read_text().splitlines()]


def test_a_killed_training_resumes_from_its_last_state_and_refuses_another_config(tiny_data, tmp_path):
    cfg = TrainConfig(steps=4, batch=2, geometry_warmup_steps=1, checkpoint_every=2)

    def killed(step, total, row):  # a kill: no Ctrl-C handler runs, the state of step 2 is what is left
        if step == 3:
            raise SystemExit(9)

    with pytest.raises(SystemExit):
        train(tiny_data, cfg, tmp_path / "ckpt", progress=killed)
    assert json.loads((tmp_path / "ckpt.state.json").read_text())["step"] == 2
    with pytest.raises(CheckpointError, match=r"another configuration \(differs in lr\).*delete .*ckpt\.state\.\*"):
        train(
            tiny_data,
            TrainConfig(steps=4, batch=2, geometry_warmup_steps=1, checkpoint_every=2, lr=1e-3),
            tmp_path / "ckpt",
        )
    other = {k: v[:2] for k, v in tiny_data.items()}
    with pytest.raises(CheckpointError, match="on other clips"):
        train(other, cfg, tmp_path / "ckpt")
    assert train(tiny_data, cfg, tmp_path / "ckpt")["resumed_at"] == 2


def test_a_shipped_float16_copy_loads_as_float32_and_plans_within_rounding(tiny_data, tmp_path):
    from evalkit.agents.geowam.train import ship_checkpoint

    train(tiny_data, TrainConfig(steps=1, batch=2), tmp_path / "full")
    ship_checkpoint(tmp_path / "full", tmp_path / "shipped")
    size = lambda name: (tmp_path / f"{name}.safetensors").stat().st_size
    assert size("shipped") < 0.55 * size("full")
    a, b = load_checkpoint(tmp_path / "full"), load_checkpoint(tmp_path / "shipped")
    assert all(p.dtype == torch.float32 for p in b.parameters())
    assert json.loads((tmp_path / "shipped.json").read_text())["weights_dtype"] == "float16"
    images = torch.from_numpy(tiny_data["images"][:1, :3]).float().div(255).permute(0, 1, 2, 5, 3, 4)
    status = torch.from_numpy(tiny_data["ego_status"][:1])
    with torch.no_grad():
        ta, tb = (m(images, status, decode_points=False)["trajectory"] for m in (a, b))
    assert torch.allclose(ta, tb, atol=1e-2) and not torch.equal(ta, tb)
