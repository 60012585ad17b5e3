"""Planners written against NAVSIM's interface (``tests/evalkit/navsim_agents.py``) run with their imports pointed at
``evalkit.navsim_compat`` and nothing else changed (issue 14)."""

import pytest

torch = pytest.importorskip("torch")

from evalkit.agents.baselines import ConstantVelocityAgent as EvalkitConstantVelocity  # noqa: E402
from evalkit.config import RunConfig  # noqa: E402
from evalkit.navsim_compat import SensorConfig, TrajectorySampling  # noqa: E402
from evalkit.run.planner_process import load_agent  # noqa: E402
from evalkit.run.runner import run  # noqa: E402


def test_a_navsim_style_constant_velocity_planner_scores_exactly_what_ours_does(tiny_navhard, tmp_path):
    ported = run(
        RunConfig(agent="tests.evalkit.navsim_agents:HoldSpeedPlanner", split="navhard-mini", limit=2),
        tmp_path / "navsim",
    )
    ours = run(RunConfig(agent="constant-velocity", split="navhard-mini", limit=2), tmp_path / "ours")
    assert ported.invalid_scenes == 0 and ported.agent == "HoldSpeedPlanner"
    assert ported.score == pytest.approx(ours.score, abs=1e-6)  # NAVSIM's float32 poses: equal to ~1e-6
    # not a vacuous equality: the ported agent drives (the curated groups are ones CV mostly fails, so the
    # sub-metrics, not the two-stage product, show it)
    assert ported.stage_one["ep"] > 0.2


def test_a_learned_navsim_style_planner_loads_a_lightning_checkpoint_and_plans(tiny_navhard, tmp_path):
    from tests.evalkit.navsim_agents import StatusRegressor

    sampling = TrajectorySampling(time_horizon=4, interval_length=0.5)
    trained = StatusRegressor(sampling, hidden=16)
    with torch.no_grad():
        for p in trained.parameters():
            p.zero_()
        trained.head.bias.copy_(torch.tensor([[2.0 * (k + 1), 0.0, 0.0] for k in range(8)]).flatten())  # 4 m/s straight
    path = tmp_path / "regressor.ckpt"
    torch.save({"state_dict": {f"agent.{k}": v for k, v in trained.state_dict().items()}, "epoch": 3}, path)
    agent = load_agent(
        "tests.evalkit.navsim_agents:StatusRegressor",
        {"trajectory_sampling": sampling, "hidden": 16, "checkpoint_path": str(path)},
    )
    assert agent.sensor_config().cameras == ()
    agent.initialize()
    from evalkit.agents.base import agent_input_from_scene
    from evalkit.scenarios.schema import load_scene
    from evalkit.scenarios.splits import ensure_split, read_manifest, scored_rows

    directory = ensure_split("navhard-mini")
    scene = load_scene(directory / f"{scored_rows(read_manifest(directory))[0]['token']}.json")
    plan = agent.compute_trajectory(agent_input_from_scene(scene))
    assert plan.poses.shape == (8, 3) and plan.poses[:, 0] == pytest.approx([2.0 * (k + 1) for k in range(8)])


def test_a_camera_agent_gets_the_cameras_its_sensor_config_names(tiny_navhard, tmp_path):
    import json

    assert SensorConfig(cam_f0=[2, 3]).to_evalkit().history_frames == 2
    assert SensorConfig.build_all_sensors().to_evalkit().cameras == ("cam_f0", "cam_l1", "cam_b0", "cam_r1")
    log = tmp_path / "seen.jsonl"
    summary = run(
        RunConfig(
            agent="tests.evalkit.navsim_agents:FrontCameraLogger",
            agent_params={"log": str(log)},
            split="navhard-mini",
            stages=1,
            limit=1,
        ),
        tmp_path / "cam",
    )
    assert summary.invalid_scenes == 0
    seen = [json.loads(line) for line in log.read_text().splitlines()]
    assert len(seen) == summary.scenes and all(s == [False, False, True, True, True] for s in seen)


def test_a_trajectory_of_another_sampling_is_refused_with_the_reason(tiny_navhard, tmp_path):
    summary = run(
        RunConfig(agent="tests.evalkit.navsim_agents:TenPosePlanner", split="navhard-mini", stages=1, limit=1),
        tmp_path / "ten",
    )
    assert summary.invalid_scenes == 2
    assert any("10 poses at 0.5 s; evalkit scores 8 poses at 0.5 s" in r for r in summary.invalid_reasons)


def test_evalkit_agents_are_not_wrapped():
    agent = EvalkitConstantVelocity()
    assert load_agent("constant-velocity").__class__ is type(agent)
