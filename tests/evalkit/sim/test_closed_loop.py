"""The closed-loop mode: a drive re-plans from what it would see, the traffic reacts, and CLS ranks planners as
driving them does (issue 18's required cases)."""

import json

import numpy as np
import pytest

from evalkit.agents.base import agent_input_from_scene
from evalkit.agents.baselines import (
    ConstantVelocityAgent,
    HumanAgent,
    IgnoreLightsAgent,
    NeverBrakesAgent,
    PDMClosedAgent,
    StopAgent,
)
from evalkit.config import DriveSettings
from evalkit.core.scene import LIGHT_NUM_SAMPLES, TrafficLight
from evalkit.core.traffic import TrafficInput, reactive_idm
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.scenarios.schema import load_scene
from evalkit.scenarios.worlds import EXTRAPOLATED, GENERATOR, extrapolated_world, scene_world
from evalkit.sim.closed_loop import Drive
from evalkit.sim.closed_loop_env import ClosedLoopEnv
from tests.helpers import agents_from, constant_speed_track, corridor_map, ego_log, make_scene


def drive(agent, scene, world, settings=DriveSettings()):
    d = Drive(scene, world, settings)
    while not d.done:
        now = d.scene_now()
        d.execute(agent.compute_trajectory(agent_input_from_scene(now), now).poses)
    return d


def first_original(generated_dir, generated_rows):
    row = next(r for r in generated_rows if r["role"] == "original")
    return load_scene(generated_dir / f"{row['token']}.json")


def test_a_drive_with_a_4_s_replan_interval_reproduces_the_one_stage_rollout_bit_for_bit(generated_dir, generated_rows):
    """Replanning every 4 s only ever executes the first plan for the first window: the ego states are the one-stage
    rollout's to the last bit in the regenerated world; in a world made from the scene alone the traffic and the
    window's whole score are too (the regenerated world also has the objects outside the scene's 100 m)."""
    scene = first_original(generated_dir, generated_rows)
    plan = HumanAgent().compute_trajectory(agent_input_from_scene(scene), scene)
    options = ScoringOptions()
    one_stage, states = score_plan(scene, plan, options)
    for world in (scene_world(scene, 8.0, cache=False), extrapolated_world(scene, 8.0)):
        d = drive(HumanAgent(), scene, world, DriveSettings(8.0, 0.25))
        assert [c.step for c in d.calls] == [0, 40]
        assert np.array_equal(d.states[:41], states)
    assert world.source == EXTRAPOLATED
    frames = reactive_idm(TrafficInput.from_scene(scene), states)
    mine = d.traffic.frames(41)
    assert mine.ids == frames.ids and np.array_equal(mine.x, frames.x) and np.array_equal(mine.y, frames.y)
    _, window, _ = d.score_window(0, options)
    assert window.score == one_stage.score
    assert {k: v for k, v in window.values.items() if k != "ec"} == {
        k: v for k, v in one_stage.values.items() if k != "ec"
    }


def test_the_regenerated_world_holds_the_scene_and_refuses_one_it_does_not(generated_dir, generated_rows):
    from dataclasses import replace

    from evalkit.scenarios.worlds import WorldError

    scene = first_original(generated_dir, generated_rows)
    world = scene_world(scene, 15.0, cache=False)
    assert world.source == GENERATOR and world.num_steps_after_t0 >= 150 + 40
    moved = replace(scene, extras=dict(scene.extras, seed=scene.extras["seed"] + 1))
    with pytest.raises(WorldError, match=f"scene {scene.token}"):
        scene_world(moved, 15.0, cache=False)
    user = replace(scene, extras={})
    assert scene_world(user, 15.0).source == EXTRAPOLATED


@pytest.mark.slow
def test_human_drives_at_the_top_and_stop_never_collides_but_makes_no_progress(tiny_navhard):
    env = ClosedLoopEnv("navhard-mini", reference_cache=False)
    scores = {}
    for agent in (HumanAgent(), StopAgent(), ConstantVelocityAgent(), PDMClosedAgent()):
        results = []
        for gid in env.group_ids():
            obs, info = env.reset(options={"token": gid})
            done, total = False, 0.0
            while not done:
                scene = env.current_scene()
                obs, reward, done, _, info = env.step(agent.compute_trajectory(env.agent_input(), scene).poses)
                total += reward
            group = env.finished_group()
            assert total == pytest.approx(group.score_windowed)  # the rewards add up to the windowed EPDMS
            assert len(group.windows()) == 4 and group.drive["planner_calls"] == 30
            results.append(group)
        scores[agent.name()] = results
    mean = {name: np.mean([g.score for g in groups]) for name, groups in scores.items()}
    assert mean["human"] > 0.7 and mean["human"] > max(mean["stop"], mean["constant-velocity"])
    for g in scores["stop"]:
        drive_record = g.scored()
        assert drive_record.value("nc") == 1.0  # a stopped ego is never at fault
        assert drive_record.value("ep") < 0.2
    assert json.loads(json.dumps(scores["human"][0].to_json()))["drive"]["world"] == GENERATOR


def _red_light_scene():
    """A straight road with a connector at x 60 ... 80 m whose light is red for the whole drive (an extrapolated
    world holds its last state), the ego at 10 m/s from x = 0."""
    lights = (TrafficLight("L0", ("c",), np.full(LIGHT_NUM_SAMPLES, int(TrafficLightState.RED), dtype=np.int8)),)
    return make_scene(scene_map=corridor_map(connector_at=(60.0, 80.0)), lights=lights, ego=ego_log(10.0))


def test_a_planner_that_ignores_red_lights_fails_tlc_closed_loop():
    scene = _red_light_scene()
    world = extrapolated_world(scene, 15.0)
    options = ScoringOptions()
    for agent, tlc in ((IgnoreLightsAgent(), 0.0), (NeverBrakesAgent(), 0.0), (PDMClosedAgent(), 1.0)):
        d = drive(agent, scene, world)
        values = [d.score_window(w, options)[1].values["tlc"] for w in d.windows()]
        assert min(values) == tlc, agent.name()
    # the one-stage frame alone does not see it: at 10 m/s the ego reaches the stop line only after 4 s
    one_stage, _ = score_plan(
        scene, IgnoreLightsAgent().compute_trajectory(agent_input_from_scene(scene), scene), options
    )
    assert one_stage.values["tlc"] == 1.0


def test_the_traffic_reacts_to_the_ego_over_the_whole_drive():
    agents = agents_from([("follower", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(-30.0, 12.0))])
    scene = make_scene(agents=agents, ego=ego_log(10.0))
    d = drive(StopAgent(), scene, extrapolated_world(scene, 15.0))
    frames = d.frames()
    assert frames.reactive.tolist() == [True] and frames.x.shape == (1, 151)
    # its log goes on at 12 m/s to x = 150 m; behind the stopped ego it stops and stays stopped to the end
    assert frames.speed[0, -40:].max() < 0.1 and frames.x[0, -1] < d.states[-1, 0]
    # (IDM's braking is capped at IDM_DECEL_MAX_MPS2, so it does touch the ego's rear: not the stopped ego's fault)


def test_a_failed_plan_ends_the_drive_invalid_with_its_time(tiny_navhard):
    from evalkit.sim.env import PlanFailure

    env = ClosedLoopEnv("navhard-mini", reference_cache=False)
    env.reset(options={"token": env.group_ids()[0]})
    env.step(np.zeros((8, 3)))
    obs, reward, done, _, info = env.step(PlanFailure("the planner raised: boom"))
    assert done and reward == 0.0
    record = env.finished_group().scored()
    assert (
        not record.valid and record.reason == "at 0.5 s of the drive: the planner raised: boom" and record.epdms == 0.0
    )
    with pytest.raises(RuntimeError, match="finished"):
        env.step(np.zeros((8, 3)))


def test_drive_settings_name_what_is_wrong():
    with pytest.raises(ValueError, match="horizon_s"):
        DriveSettings(3.0)
    with pytest.raises(ValueError, match="replan_hz"):
        DriveSettings(15.0, 3.0)  # 0.333 s is not on the 0.1 s grid
    assert DriveSettings(15.0, 0.25).replan_steps == 40 and DriveSettings().num_steps == 150


def test_the_gym_environment_passes_check_env(tiny_navhard):
    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    env = gym.make("evalkit/ClosedLoop-v0", split="navhard-mini", horizon_s=4.0, reference_cache=False)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.slow
def test_a_closed_loop_run_writes_results_and_a_recording_of_the_whole_drive(tiny_navhard, tmp_path):
    from evalkit.config import RunConfig
    from evalkit.results.rundir import RunDir
    from evalkit.run.runner import run

    out = tmp_path / "cl"
    summary = run(
        RunConfig(agent="constant-velocity", split="navhard-mini", mode="closed-loop", limit=2, record="all"), out
    )
    assert summary.metric == "cls" and summary.metric_version == "cls-evalkit-r2"
    assert summary.extra["closed_loop"]["planner_calls"] == 60 and summary.extra["closed_loop"]["worlds"] == {
        GENERATOR: 2
    }
    groups = RunDir(out).groups()
    assert [g.kind for g in groups] == ["closed_loop"] * 2 and summary.score == pytest.approx(
        np.mean([g.score for g in groups])
    )
    assert summary.extra["epdms_windowed"] == pytest.approx(np.mean([g.score_windowed for g in groups]))
    for g in groups:
        assert (out / "recordings" / f"{g.id}.rrd").stat().st_size > 10_000
    assert not (out / "trajectories.json").exists()  # a drive's 30 plans are no one-plan-per-scene submission
    # a second run with another horizon is another configuration: it is not resumed into this directory
    from evalkit.results.rundir import RunDirError

    with pytest.raises(RunDirError, match="another configuration"):
        run(
            RunConfig(agent="constant-velocity", split="navhard-mini", mode="closed-loop", limit=2, horizon_s=8.0),
            out,
            resume=True,
        )
    # without --record, `evalkit view` drives it again to record it (the same drive: every step is deterministic)
    from evalkit.cli import main

    plain_run = tmp_path / "plain"
    run(RunConfig(agent="constant-velocity", split="navhard-mini", mode="closed-loop", limit=1), plain_run)
    gid = RunDir(plain_run).group_ids()[0]
    assert main(["view", str(plain_run), gid, "--no-viewer"]) == 0
    assert (plain_run / "recordings" / f"{gid}.rrd").stat().st_size > 10_000
    assert RunDir(plain_run).groups()[0].score == groups[0].score
