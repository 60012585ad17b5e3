"""NAVSIM agents written against NAVSIM's interface run after changing their imports only (issue 14)."""

import pytest

torch = pytest.importorskip("torch")

from agents.baselines import ConstantVelocityAgent as EvalkitConstantVelocity  # noqa: E402
from evalkit.navsim_compat import SensorConfig, TrajectorySampling  # noqa: E402
from evalkit.runner import run  # noqa: E402
from evalkit.config import RunConfig  # noqa: E402
from evalkit.planner_process import load_agent  # noqa: E402


def test_navsims_constant_velocity_agent_scores_exactly_what_ours_does(tiny_navhard, tmp_path):
    ported = run(RunConfig(agent="tests.evalkit.navsim_agents:ConstantVelocityAgent", split="navhard-mini", limit=2), tmp_path / "navsim")
    ours = run(RunConfig(agent="constant-velocity", split="navhard-mini", limit=2), tmp_path / "ours")
    assert ported["invalid_scenes"] == 0 and ported["agent"] == "ConstantVelocityAgent"
    assert ported["epdms"] == pytest.approx(ours["epdms"], abs=1e-6)  # NAVSIM's float32 poses: equal to ~1e-6
    # not a vacuous equality: the ported agent drives (the curated groups are ones CV mostly fails, so the
    # sub-metrics, not the two-stage product, show it)
    assert ported["stage_one"]["ep"] > 0.2


def test_navsims_ego_status_mlp_loads_a_lightning_checkpoint_and_plans(tiny_navhard, tmp_path):
    from tests.evalkit.navsim_agents import EgoStatusMLPAgent

    sampling = TrajectorySampling(time_horizon=4, interval_length=0.5)
    trained = EgoStatusMLPAgent(sampling, hidden_layer_dim=16, lr=1e-3)
    with torch.no_grad():
        for p in trained.parameters():
            p.zero_()
        trained._mlp[-1].bias.copy_(torch.tensor([[2.0 * (k + 1), 0.0, 0.0] for k in range(8)]).flatten())  # 4 m/s straight
    path = tmp_path / "mlp.ckpt"
    torch.save({"state_dict": {f"agent.{k}": v for k, v in trained.state_dict().items()}}, path)
    agent = load_agent("tests.evalkit.navsim_agents:EgoStatusMLPAgent",
                       {"trajectory_sampling": sampling, "hidden_layer_dim": 16, "lr": 1e-3, "checkpoint_path": str(path)})
    assert agent.sensor_config().cameras == ()
    agent.initialize()
    from agents.base import agent_input_from_scene
    from scenarios.schema import load_scene
    from scenarios.splits import ensure_split, read_manifest, scored_rows

    directory = ensure_split("navhard-mini")
    scene = load_scene(directory / f"{scored_rows(read_manifest(directory))[0]['token']}.json")
    plan = agent.compute_trajectory(agent_input_from_scene(scene))
    assert plan.poses.shape == (8, 3) and plan.poses[:, 0] == pytest.approx([2.0 * (k + 1) for k in range(8)])


def test_a_camera_agent_gets_the_cameras_its_sensor_config_names(tiny_navhard, tmp_path):
    import json

    assert SensorConfig(cam_f0=[2, 3]).to_evalkit().history_frames == 2
    assert SensorConfig.build_all_sensors().to_evalkit().cameras == ("cam_f0", "cam_l1", "cam_b0", "cam_r1")
    log = tmp_path / "seen.jsonl"
    summary = run(RunConfig(agent="tests.evalkit.navsim_agents:FrontCameraAgent", agent_params={"log": str(log)},
                            split="navhard-mini", stages=1, limit=1), tmp_path / "cam")
    assert summary["invalid_scenes"] == 0
    seen = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(seen) == summary["scenes"] and all(s == [False, False, True, True, True] for s in seen)


def test_a_trajectory_of_another_sampling_is_refused_with_the_reason(tiny_navhard, tmp_path):
    summary = run(RunConfig(agent="tests.evalkit.navsim_agents:TenPoseAgent", split="navhard-mini", stages=1, limit=1), tmp_path / "ten")
    assert summary["invalid_scenes"] == 2
    assert any("10 poses at 0.5 s; evalkit scores 8 poses at 0.5 s" in r for r in summary["invalid_reasons"])


def test_evalkit_agents_are_not_wrapped():
    agent = EvalkitConstantVelocity()
    assert load_agent("constant-velocity").__class__ is type(agent)
