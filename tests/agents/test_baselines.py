import numpy as np
import pytest

from evalkit.agents.base import agent_input_from_scene
from evalkit.agents.baselines import ConstantVelocityAgent, HumanAgent, PDMClosedAgent, StopAgent
from evalkit.core.types import TrajectoryError
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.scenarios.schema import load_scene


@pytest.fixture(scope="module")
def scenes(generated_dir, generated_rows):
    return {
        r["family"]: load_scene(generated_dir / f"{r['token']}.json") for r in generated_rows if r["role"] == "single"
    }


def test_constant_velocity_goes_straight_at_the_current_speed(scenes):
    scene = scenes["highway_cruise"]
    plan = ConstantVelocityAgent().compute_trajectory(agent_input_from_scene(scene)).poses
    speed = float(np.hypot(*scene.ego.history_velocity[-1]))
    assert np.allclose(plan[:, 0], 0.5 * speed * np.arange(1, 9)) and np.all(plan[:, 1:] == 0)


def test_stop_stays_and_human_replays_the_log(scenes):
    scene = scenes["cut_in"]
    assert np.all(StopAgent().compute_trajectory(agent_input_from_scene(scene)).poses == 0)
    assert np.array_equal(
        HumanAgent().compute_trajectory(agent_input_from_scene(scene), scene).poses, scene.ego.future_poses
    )


def test_pdm_closed_plans_what_the_scorer_would_and_needs_the_scene(scenes):
    agent = PDMClosedAgent()
    with pytest.raises(TrajectoryError, match="needs the scene"):
        agent.compute_trajectory(agent_input_from_scene(scenes["cut_in"]))
    # (not at junctions: PDM-Closed plans along its corridor only, so a vehicle crossing it can hit it, as NAVSIM's
    # PDM-Closed can be hit, and its centreline through a roundabout can cut the kerb)
    for family in ("highway_cruise", "blocked_lane", "stop_and_go", "pedestrian_crossing"):
        scene = scenes[family]
        plan = agent.compute_trajectory(agent_input_from_scene(scene), scene)
        score, _ = score_plan(scene, plan, ScoringOptions(traffic="log"))
        # it drives (EP near its own normaliser) without hitting anything or leaving the road
        assert score.metrics["nc"].value == 1.0 and score.metrics["dac"].value == 1.0, family
        assert score.metrics["ep"].value > 0.8, family
