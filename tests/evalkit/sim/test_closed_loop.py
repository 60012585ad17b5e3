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
from evalkit.core.frames import absolute_to_relative_poses
from evalkit.core.scene import LIGHT_NUM_SAMPLES, TrafficLight
from evalkit.core.traffic import TrafficInput, log_replay, reactive_idm
from evalkit.core.types import AgentType, TrafficLightState, Trajectory
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.metrics.closed_loop import drive_score, drive_values
from evalkit.scenarios.schema import load_scene
from evalkit.scenarios.worlds import EXTRAPOLATED, GENERATOR, extrapolated_world, scene_world
from evalkit.sim.closed_loop import Drive, log_filter, logged_window_values, reference_progress_m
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
        # no progress where PDM-Closed's reference drive goes on; where the reference itself waits (at a red light,
        # behind a blocked lane's stopped car) braking to a stop keeps a third of its progress (0.34 and 0.30 here)
        held = drive_record.family in ("signalized_intersection", "blocked_lane")
        assert drive_record.value("ep") < (0.4 if held else 0.2)
    assert sum(g.scored().value("mp") == 0.0 for g in scores["stop"]) > len(scores["stop"]) / 2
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


def test_pdm_closed_stops_behind_a_parked_car_closed_loop_and_plans_its_chosen_idm_proposal():
    """PDM-Closed's plan is its chosen IDM proposal, as NAVSIM's planner returns it (the generator's trajectory),
    not that proposal's tracked states: the drive tracks the plan again, and a plan tracked twice lagged behind its
    own stops. Found in the population sweep (PDM-Closed hit the stopped car in 16 of navhard's 17 blocked lanes);
    here at 10 m/s behind a car parked 40 m ahead the double-tracked plan hit it at 4-12 s (NC 0 in two windows)."""
    from evalkit.core import constants as C
    from evalkit.core.types import StateIndex as S
    from evalkit.metrics.context import map_layers, observation_from_traffic
    from evalkit.metrics.pdm_closed import pdm_closed

    parked = agents_from([("parked", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(40.0, 0.0))])
    scene = make_scene(agents=parked, ego=ego_log(10.0))
    agent = PDMClosedAgent()
    plan = agent.compute_trajectory(agent_input_from_scene(scene), scene)
    state0 = agent.initial_state(scene)
    frames = log_replay(TrafficInput.from_scene(scene), np.repeat(state0[None], C.NUM_SIM_STATES, axis=0))
    chosen = pdm_closed(
        state0, map_layers(scene.map, scene.ego.current_pose), observation_from_traffic(frames, (), scene.map)
    )
    idm_poses = chosen.proposals[chosen.index][5::5]
    np.testing.assert_allclose(plan.poses, absolute_to_relative_poses(scene.ego.current_pose, idm_poses), atol=1e-9)
    assert not np.allclose(idm_poses, chosen.states[5::5, [S.X, S.Y, S.HEADING]], atol=0.05)  # tracking moves it
    world = extrapolated_world(scene, 15.0)
    d = drive(agent, scene, world)
    assert [d.score_window(w, ScoringOptions())[1].values["nc"] for w in d.windows()] == [1.0] * 4
    gap_m = 40.0 - 2.25 - (d.states[-1, S.X] + C.EGO_REAR_AXLE_TO_FRONT_M)
    assert 0.0 < gap_m < 2.0 and abs(d.states[-1, S.VELOCITY_X]) < 0.1  # stopped just behind it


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
    assert summary.metric == "cls" and summary.metric_version == "cls-evalkit-r4"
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


# --- known answers (issue 34) ----------------------------------------------------------------------------------------


def _drive_score(d, scene, world, options=ScoringOptions()):
    windows = [d.score_window(w, options)[1] for w in d.windows()]
    progress = d.progress_m()
    reference = reference_progress_m(scene, world, d.settings, cache=False)
    return windows, drive_values([w.values for w in windows], progress, reference), progress, reference


def test_stop_on_an_empty_road_is_safe_and_scores_no_progress():
    scene = make_scene(ego=ego_log(10.0))  # the corridor, no object, no light
    world = extrapolated_world(scene, 15.0)
    windows, values, progress, reference = _drive_score(drive(StopAgent(), scene, world), scene, world)
    # by hand: from 10 m/s the tracker brakes to rest within a few metres; PDM-Closed drives on at ~15 m/s, far more
    # than 5 m, so EP = progress / reference < 0.2 and MP (nuPlan's making-progress multiplier) is 0, hence CLS 0
    assert reference > 100.0 and progress < 0.2 * reference
    assert values["mp"] == 0.0 and drive_score(values) == 0.0
    assert all(values[m] == 1.0 for m in ("nc", "dac", "ddc", "tlc"))  # it broke no rule: only progress fails
    # the failing case's counterpart: PDM-Closed on the same road makes progress, MP 1
    _, pdm, _, _ = _drive_score(drive(PDMClosedAgent(), scene, world), scene, world)
    assert pdm["mp"] == 1.0 and drive_score(pdm) > 0.9


class _SwerveAt6s:
    """Keeps to the lane centre (y = 0) at 10 m/s, except that the plan made at 5.0 s of the drive aims
    ``SWERVE_Y_M`` to the left, off the 4 m-wide road (its box leaves it at 6.0 s): a path that eases over within
    2 s, in the world frame, handed to the tracker in the ego frame."""

    SWERVE_Y_M = 4.0

    def name(self):
        return "swerve-at-6s"

    def compute_trajectory(self, agent_input, scene):
        t_s = scene.extras.get("drive_step", 0) * 0.1
        pose = scene.ego.current_pose
        target = self.SWERVE_Y_M if abs(t_s - 5.0) < 1e-9 else 0.0
        u = np.minimum(1.0, np.arange(0, 9) / 4.0)
        ease = u * u * (3.0 - 2.0 * u)
        x = pose[0] + 5.0 * np.arange(0, 9)
        y = pose[1] + (target - pose[1]) * ease
        yaw = np.arctan2(np.gradient(y), np.gradient(x))
        return Trajectory(absolute_to_relative_poses(pose, np.column_stack([x, y, yaw])[1:]))


def test_a_swerve_off_the_road_at_6_s_fails_dac_in_the_window_holding_6_s_only():
    scene = make_scene(ego=ego_log(10.0))
    world = extrapolated_world(scene, 15.0)
    d = drive(_SwerveAt6s(), scene, world)
    windows, values, _, _ = _drive_score(d, scene, world)
    assert d.windows() == (0, 40, 80, 110)  # 0-4, 4-8, 8-12, 11-15 s
    assert [w.values["dac"] for w in windows] == [1.0, 0.0, 1.0, 1.0]
    assert windows[1].metrics["dac"].first_step + 40 == 60  # off the road at 6.0 s of the drive, back before 8 s
    assert values["dac"] == 0.0 and drive_score(values) == 0.0
    # the same drive without the swerve keeps every window on the road
    straight = drive(HumanAgent(), scene, world)
    assert [w.values["dac"] for w in _drive_score(straight, scene, world)[0]] == [1.0] * 4


def test_a_drive_that_ends_far_beyond_the_map_is_scored_off_the_road_in_every_window_it_leaves():
    """Constant velocity at 40 m/s on the corridor (x -100 .. 300 m): its rear axle is at x = 440 m when the last
    window opens at 11 s, 140 m past the road's end, beyond the 100 m a window's map is cut to. That window is
    scored like the others (off the road: DAC 0), not left without a map; found by the population sweep
    (constant velocity at 1.2 of its speed on navhard)."""
    scene = make_scene(ego=ego_log(40.0))
    world = extrapolated_world(scene, 15.0)
    d = drive(ConstantVelocityAgent(), scene, world)
    assert d.windows() == (0, 40, 80, 110)
    assert d.scene_at(110).map.lanes  # the nearest road is kept
    windows, values, _, _ = _drive_score(d, scene, world)
    # by hand: the box's front (about 4 m ahead of the rear axle) passes x = 300 m at 7.4 s, in the 4-8 s window
    assert [w.values["dac"] for w in windows] == [1.0, 0.0, 0.0, 0.0]
    assert values["dac"] == 0.0 and drive_score(values) == 0.0


def test_the_human_on_log_replay_drives_as_its_log_does(tiny_navhard):
    """The known answer for the whole closed loop: on log-replay traffic in its regenerated world, the human agent
    (re-planning on the logged expert's next 4 s) scores what the logged expert states themselves score, driven
    without planner or tracker (``drive_the_log``). Only the weighted sub-metrics may differ, never a multiplier:
    per drive NC, DAC, DDC, TLC and MP agree, and the CLS differs by at most 0.15. The largest possible difference is
    HC, the log's commanded accelerations being raw where the tracker's are smooth (HC 0 against 1 in a drive: 2/14 =
    0.143), though a window where the log's HC is 0 is filtered in both drives; TTC and LK may flip in one window of
    four (5/14 x 1/4 = 0.089, 2/14 x 1/4 = 0.036). On navhard-mini: CLS 81.9 against 81.7 over 10 drives, at most
    0.013 apart (before the log filter: 78.3 against 73.8, 0.143 apart, HC)."""
    env = ClosedLoopEnv("navhard-mini", traffic="log", reference_cache=False)
    agent, human, log = HumanAgent(), [], []
    for gid in env.group_ids():
        env.reset(options={"token": gid})
        done = False
        while not done:
            _, _, done, _, _ = env.step(agent.compute_trajectory(env.agent_input(), env.current_scene()).poses)
        human.append(env.finished_group())
        log.append(env.drive_the_log(gid))
    for h, g in zip(human, log):
        for m in ("nc", "dac", "ddc", "tlc", "mp"):
            assert h.scored().value(m) == g.scored().value(m), (h.id, m)
        assert abs(h.score - g.score) <= 0.15, h.id


def test_a_drive_that_keeps_to_its_log_meets_its_logs_traffic_exactly_in_reactive_mode(tiny_navhard):
    """Reactive traffic in a drive follows its log until the ego presses a vehicle harder than the logged driver
    did: the logged expert's own drive therefore meets the log-replay traffic bit for bit (before issue 34, pure
    IDM lost the log's speed profile within seconds, so the logged human met traffic its log never had)."""
    from evalkit.core.traffic import log_replay

    env = ClosedLoopEnv("navhard-mini", traffic="reactive", reference_cache=False)
    moved = 0
    for gid in env.group_ids():
        env.drive_the_log(gid)
        d = env.drive
        frames, replay = d.traffic.frames(), log_replay(d.traffic.inp, d.states)
        rows = [list(replay.ids).index(i) for i in frames.ids]
        logged = frames.valid & replay.valid[rows]  # past its log's end a vehicle drives on with IDM
        for name in ("x", "y", "heading"):
            got, want = getattr(frames, name), getattr(replay, name)[rows]
            assert np.array_equal(got[logged], want[logged]), (gid, name)
        moved += int(frames.reactive.sum())
    assert moved > 0  # the vehicles were reactive ones, not replayed kinds
    # the failing case: a drive that stops dead presses the vehicle behind it, which leaves its log
    stop = Drive(env.scene(gid), d.world, d.settings)
    while not stop.done:
        stop.execute(StopAgent().compute_trajectory(agent_input_from_scene(stop.scene_now()), stop.scene_now()).poses)
    f, r = stop.traffic.frames(), log_replay(stop.traffic.inp, stop.states)
    rows = [list(r.ids).index(i) for i in f.ids]
    logged = f.valid & r.valid[rows]
    assert not np.array_equal(f.x[logged], r.x[rows][logged])


def test_the_logs_own_failures_filter_a_window_as_the_humans_do():
    """NAVSIM's filter with the logged expert's drive as the human: a sub-metric the log scores exactly 0 in a window
    is 1 for the planner there; a log's 0.5 (DDC's half) filters nothing, EC is never filtered."""
    scene = make_scene(ego=ego_log(10.0))
    left = np.column_stack([5.0 * np.arange(1, 9), np.linspace(0.5, 3.0, 8), np.zeros(8)])  # off the 4 m road
    score, _ = score_plan(scene, left, ScoringOptions(human_filter=False))
    assert (score.values["dac"], score.values["ddc"], score.values["lk"]) == (0.0, 0.5, 0.0) and score.score == 0.0
    same = log_filter(score, {"dac": 0.5, "nc": 0.0, "ec": 0.0})  # a 0.5 is no failure; nc is 1 already
    assert same is score
    excused = log_filter(score, {"dac": 0.0, "ddc": 0.0})
    assert excused.values["dac"] == excused.values["ddc"] == 1.0 and excused.filtered == ("dac", "ddc")
    assert excused.metrics["dac"].value == 0.0  # the planner's own result is kept beside
    # by hand: every multiplier 1, then (5 EP + 5 TTC + 2 LK + 2 HC) / 14 with TTC 1, LK 0, HC 1 (EC NaN drops out)
    assert excused.score == pytest.approx((5.0 * score.values["ep"] + 5.0 + 0.0 + 2.0) / 14.0)


def test_a_drive_is_filtered_where_its_log_fails_and_nowhere_else(tiny_navhard):
    env = ClosedLoopEnv("navhard-mini", reference_cache=False)
    for gid in env.group_ids()[:2]:
        raw, filtered = env.drive_the_log(gid, filtered=False), env.drive_the_log(gid)
        logged = logged_window_values(env.scene(gid), env.drive.world, env.drive.settings, env.options, cache=False)
        windows = lambda g: [r for r in g.records if r.role == "window"]
        assert len(logged) == len(windows(raw)) == 4
        for log, r, f in zip(logged, windows(raw), windows(filtered)):
            assert all(r.raw[m] == log[m] for m in ("nc", "dac", "ddc", "tlc", "ttc", "lk", "hc"))  # (EP: by itself)
            for m in ("nc", "dac", "ddc", "tlc"):
                assert f.value(m) == (1.0 if log[m] == 0.0 else r.value(m)), (gid, m)
    # no log, no log filter: an extrapolated world; and the filter switched off
    scene = make_scene(ego=ego_log(10.0))
    assert logged_window_values(scene, extrapolated_world(scene, 15.0), DriveSettings(), ScoringOptions()) is None
    world = env.drive.world
    assert logged_window_values(env.scene(gid), world, env.drive.settings, ScoringOptions(human_filter=False)) is None
