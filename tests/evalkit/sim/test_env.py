import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import evalkit.env  # noqa: F401  (importing the public evalkit.env registers evalkit/PseudoSim-v0)
from evalkit.agents.baselines import ConstantVelocityAgent, HumanAgent
from evalkit.sim.env import PlanFailure, PseudoSimEnv


def play(env, agent, group_id):
    obs, info = env.reset(options={"token": group_id})
    done, rewards = False, []
    while not done:
        obs, reward, done, truncated, info = env.step(agent.compute_trajectory(env.agent_input(), env.current_scene()))
        rewards.append(reward)
    return env.finished_group(), rewards


def test_check_env_passes(tiny_navhard):
    env = gym.make("evalkit/PseudoSim-v0", split="navhard-mini", stages=1)
    check_env(env.unwrapped, skip_render_check=True)


def test_a_two_stage_episode_scores_every_scene_of_its_group(tiny_navhard):
    env = PseudoSimEnv("navhard-mini")
    gid = env.group_ids()[0]
    group, rewards = play(env, HumanAgent(), gid)
    assert len(rewards) == 2 + 2 * 2
    records = group.records
    assert [r.role for r in records] == [
        "original",
        "previous",
        "synthetic_now",
        "synthetic_prev",
        "synthetic_now",
        "synthetic_prev",
    ]
    assert all(r.valid for r in records)
    # EC: both members of a pair share one value
    assert records[0].value("ec") == records[1].value("ec") and records[2].value("ec") == records[3].value("ec")
    w_now = [records[2].weight, records[4].weight]
    assert sum(w_now) == pytest.approx(1.0)
    s_g = 0.5 * (
        records[0].epdms * (records[2].weight * records[2].epdms + records[4].weight * records[4].epdms)
        + records[1].epdms * (records[3].weight * records[3].epdms + records[5].weight * records[5].epdms)
    )
    assert group.score == pytest.approx(s_g)
    assert [r.token for r in group.stage_one()] == [records[0].token, records[1].token]
    assert [[r.token for r in side] for side in group.stage_two_sides()] == [
        [records[2].token, records[4].token],
        [records[3].token, records[5].token],
    ]


def test_a_failed_plan_is_recorded_invalid_and_the_episode_goes_on(tiny_navhard):
    env = PseudoSimEnv("navhard-mini", stages=1)
    obs, info = env.reset(options={"token": env.group_ids()[0]})
    obs, reward, done, _, info = env.step(PlanFailure("agent raised RuntimeError: boom"))
    assert reward == 0.0 and not done
    obs, reward, done, _, info = env.step(np.full((8, 3), np.nan))
    assert done
    first, second = env.finished_group().records
    assert info["group"]["records"][0]["nc"] is None  # infos carry None where a metric could not be computed
    assert not first.valid and "boom" in first.reason
    assert not second.valid and "non-finite" in second.reason
    assert first.epdms == 0.0 and math.isnan(first.value("nc"))


def test_one_stage_episode_takes_ec_from_the_predecessor(tiny_navhard):
    env = PseudoSimEnv("navtest-mini", stages=1)
    group, rewards = play(env, HumanAgent(), env.group_ids()[0])
    previous, frame = group.records
    assert previous.role == "previous" and frame.role == "single"
    assert frame.value("ec") in (0.0, 1.0) and math.isnan(previous.value("ec"))
    assert group.score == frame.epdms and group.scored() is frame and group.stage_one() == [frame]


def test_unknown_group_and_bad_options_are_named(tiny_navhard):
    env = PseudoSimEnv("navhard-mini")
    with pytest.raises(KeyError, match="not in split"):
        env.reset(options={"token": "nope"})
    with pytest.raises(ValueError, match="traffic"):
        PseudoSimEnv("navhard-mini", traffic="idm")


def test_exact_mode_starts_stage_two_where_the_agents_plan_went(tiny_navhard):
    from evalkit.core.tracker import simulate_plan
    from evalkit.metrics.api import scene_initial_state

    env = PseudoSimEnv("navhard-mini", mode="exact")
    gid = env.group_ids()[0]
    agent = ConstantVelocityAgent()
    original = env.scene(gid)
    plan = agent.compute_trajectory(__import__("evalkit.agents.base", fromlist=["x"]).agent_input_from_scene(original))
    reached = simulate_plan(scene_initial_state(original), plan)
    group, rewards = play(env, agent, gid)
    exact = [r for r in group.records if r.exact]
    assert [r.role for r in exact] == ["synthetic_now", "synthetic_prev"]
    assert exact[0].start_point == pytest.approx(reached[40, :2].tolist(), abs=1e-9)
    assert exact[1].start_point == pytest.approx(reached[35, :2].tolist(), abs=1e-9)
    assert exact[0].value("ec") == exact[1].value("ec")
    o, p = group.records[0].epdms, group.records[1].epdms
    assert group.score_exact == pytest.approx(0.5 * (o * exact[0].epdms + p * exact[1].epdms))
    assert not any(r.exact for side in group.stage_two_sides() for r in side)  # NAVSIM's stage 2 never sees them
    assert len(rewards) == 2 + 2 * 2 + 2


def test_vector_environments_work(tiny_navhard):
    envs = gym.make_vec("evalkit/PseudoSim-v0", num_envs=2, vectorization_mode="sync", split="navhard-mini", stages=1)
    obs, info = envs.reset(seed=3)
    assert obs["ego_status"].shape == (2, 4, 11)
    finished = np.zeros(2, bool)
    for _ in range(4):
        speed = obs["ego_status"][:, -1, 3]
        actions = np.stack([np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)]) for v in speed])
        obs, reward, terminated, truncated, info = envs.step(actions)
        finished |= terminated
        assert np.all((reward >= 0) & (reward <= 1))
    assert finished.all()
    envs.close()


def test_camera_observations_for_agents_that_ask_for_them(tiny_navhard):
    env = PseudoSimEnv("navhard-mini", stages=1, cameras=2)
    obs, info = env.reset(options={"token": env.group_ids()[0]})
    assert obs["rgb"].shape == (2, 4, 32, 64, 3) and obs["rgb"].dtype == np.uint8
    assert obs["points"].shape == (2, 4, 32, 64, 3) and obs["valid"].shape == (2, 4, 32, 64)
    assert env.observation_space.contains(obs)
    frames = env.agent_input().cameras
    assert len(frames) == 2 and np.array_equal(frames[-1].rgb, obs["rgb"][-1])
    # the older frame was taken 0.5 s earlier, from the logged pose then: the images differ
    assert not np.array_equal(obs["rgb"][0], obs["rgb"][1])
    obs, *_ = env.step(ConstantVelocityAgent().compute_trajectory(env.agent_input()))
    assert obs["rgb"].shape == (2, 4, 32, 64, 3)


class CameraAgent(ConstantVelocityAgent):
    def sensor_config(self):
        from evalkit.agents.base import SensorConfig

        return SensorConfig(cameras=("cam0", "cam1", "cam2", "cam3"), history_frames=1)

    def compute_trajectory(self, agent_input, scene=None):
        assert len(agent_input.cameras) == 1 and agent_input.cameras[0].rgb.shape == (4, 32, 64, 3)
        return super().compute_trajectory(agent_input)


def test_the_runner_renders_cameras_for_an_agent_that_asks(tiny_navhard, tmp_path):
    from evalkit.run.runner import RunConfig, run

    summary = run(
        RunConfig(agent="tests.evalkit.sim.test_env:CameraAgent", split="navhard-mini", stages=1, limit=1),
        tmp_path / "cam",
    )
    assert summary.invalid_scenes == 0
