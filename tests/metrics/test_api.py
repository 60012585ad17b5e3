import numpy as np
import pytest

from evalkit.core.types import AgentType, TrajectoryError
from evalkit.metrics.api import ScoringOptions, score_plan, score_rollout
from evalkit.metrics.context import map_layers
from evalkit.metrics.definition import METRIC_NAMES
from evalkit.metrics.epdms import epdms
from evalkit.metrics.pdm_closed import pdm_closed
from evalkit.scenarios.schema import load_scene
from tests.helpers import agents_from, constant_speed_track, line_states, make_scene, observe


def cv_plan(scene):
    v = scene.ego.history_velocity[-1, 0]
    return np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)])


def test_score_plan_on_generated_scenes_is_consistent_and_deterministic(generated_dir, generated_rows):
    rows = [r for r in generated_rows if r["role"] == "single"][:6]
    for row in rows:
        scene = load_scene(generated_dir / f"{row['token']}.json")
        first, states = score_plan(scene, scene.ego.future_poses)
        again, _ = score_plan(scene, scene.ego.future_poses)
        assert first.score == again.score and first.values == pytest.approx(again.values, nan_ok=True)
        assert states.shape == (41, 11)
        assert set(first.values) == set(METRIC_NAMES)
        assert first.score == pytest.approx(epdms(first.values))
        assert first.human is not None  # real frames get the human filter
        assert np.isnan(first.values["ec"]) and not first.metrics["ec"].valid


def test_the_human_filter_only_runs_on_real_frames(generated_dir, generated_rows):
    synthetic = next(r for r in generated_rows if r["role"] == "synthetic_now")
    scene = load_scene(generated_dir / f"{synthetic['token']}.json")
    result, _ = score_plan(scene, cv_plan(scene))
    assert result.human is None
    forced, _ = score_plan(scene, cv_plan(scene), ScoringOptions(human_filter=True))
    assert forced.human is not None


def test_ec_from_the_previous_plan(generated_dir, generated_rows):
    row = next(r for r in generated_rows if r["role"] == "single")
    scene = load_scene(generated_dir / f"{row['token']}.json")
    prev = load_scene(generated_dir / f"{row['previous_token']}.json")
    _, prev_states = score_plan(prev, prev.ego.future_poses)
    result, _ = score_plan(scene, scene.ego.future_poses, previous_states=prev_states, previous_offset_s=0.5)
    assert result.metrics["ec"].valid and result.values["ec"] in (0.0, 1.0)


def test_score_rollout_rejects_misshaped_states(generated_dir, generated_rows):
    row = next(r for r in generated_rows if r["role"] == "single")
    scene = load_scene(generated_dir / f"{row['token']}.json")
    from evalkit.core.traffic import TrafficInput, log_replay

    states = line_states(0.0, 5.0)
    frames = log_replay(TrafficInput.from_scene(scene), states)
    with pytest.raises(TrajectoryError, match=r"expected shape \(41, 11\)"):
        score_rollout(scene, states[:40], frames)
    bad = states.copy()
    bad[3, 0] = np.nan
    with pytest.raises(TrajectoryError, match="non-finite"):
        score_rollout(scene, bad, frames)


def test_pdm_closed_drives_the_lane_and_stops_behind_a_stopped_car():
    scene = make_scene()
    layers = map_layers(scene.map, scene.ego.current_pose)
    state0 = line_states(0.0, 10.0)[0]
    free = pdm_closed(state0, layers, observe(scene))
    assert free.scores.shape == (15,) and free.proposals.shape == (15, 41, 3)
    assert free.states[-1, 0] > 35.0 and abs(free.states[-1, 1]) < 0.3  # about 10 m/s on the lane centre
    car = ("car", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(40.0, 0.0))
    blocked = make_scene(agents=agents_from([car]))
    plan = pdm_closed(state0, map_layers(blocked.map, blocked.ego.current_pose), observe(blocked))
    ego_front = plan.states[:, 0] + 4.049
    assert ego_front.max() < 40.0 - 2.25  # stops behind the car's rear


# --- scoring someone else's data: every input given, nothing re-derived ------------------------------------------
from unittest import mock  # noqa: E402

from evalkit.core.scene import AGENT_NUM_SAMPLES, AGENT_T0_INDEX, Lane, TrafficLight  # noqa: E402
from evalkit.core.traffic import TrafficInput, log_replay  # noqa: E402
from evalkit.core.types import TrafficLightState  # noqa: E402
from evalkit.metrics.api import build_scene, object_frames, object_tracks  # noqa: E402
from evalkit.metrics.comfort import history_series  # noqa: E402
from tests.helpers import corridor_map, ego_log, red_light  # noqa: E402

NO_FILTER = ScoringOptions(human_filter=False)


def _replay(scene, states):
    return log_replay(TrafficInput.from_scene(scene), states)


def test_given_reference_states_normalise_ep_and_pdm_closed_is_not_planned():
    scene = make_scene()
    agent, reference = line_states(0.0, 5.0), line_states(0.0, 10.0)  # 20 m and 40 m of centre progress
    with mock.patch("evalkit.metrics.api.pdm_closed", side_effect=AssertionError("PDM-Closed must not be re-planned")):
        result = score_rollout(scene, agent, _replay(scene, agent), NO_FILTER, reference_states=reference)
    assert result.reference_progress_m == pytest.approx(40.0, abs=1e-6)
    assert result.values["ep"] == pytest.approx(20.0 / 40.0, abs=1e-6)
    # A reference that leaves the road has multiplier product 0: it drops out of the normaliser, EP = 20 / 20 = 1.
    off_road = line_states(0.0, 10.0, y=6.0)
    result = score_rollout(scene, agent, _replay(scene, agent), NO_FILTER, reference_states=off_road)
    assert result.progress_normaliser_m == pytest.approx(20.0, abs=1e-6) and result.values["ep"] == 1.0


def test_given_human_states_drive_the_false_positive_filter():
    scene = make_scene()
    agent = line_states(0.0, 8.0, y=6.0)  # off the road: DAC 0
    frames = _replay(scene, agent)
    kept = score_rollout(
        scene, agent, frames, ScoringOptions(human_filter=True), human_states=line_states(0.0, 8.0), human_frames=frames
    )
    assert kept.values["dac"] == 0.0 and kept.human["dac"].value == 1.0
    forgiven = score_rollout(
        scene,
        agent,
        frames,
        ScoringOptions(human_filter=True),
        human_states=line_states(0.0, 8.0, y=6.0),
        human_frames=frames,
    )
    assert forgiven.human["dac"].value == 0.0 and forgiven.values["dac"] == 1.0 and "dac" in forgiven.filtered
    with pytest.raises(TrajectoryError, match="human_states"):
        score_rollout(scene, agent, frames, ScoringOptions(human_filter=True), human_states=agent[:8])


def test_no_past_trajectory_gives_hc_one_as_navsim():
    scene = make_scene()
    braking = line_states(0.0, 10.0, accel=-6.0)  # fails the longitudinal-acceleration bound with a past
    frames = _replay(scene, braking)
    with_past = score_rollout(scene, braking, frames, NO_FILTER)
    assert with_past.metrics["hc"].value == 0.0 and "lon_accel" in with_past.metrics["hc"].detail
    assert score_rollout(scene, braking, frames, NO_FILTER, history=None).metrics["hc"].value == 1.0
    ego = ego_log(10.0)
    past = history_series(ego.history_pose, ego.history_velocity, ego.history_acceleration)
    assert score_rollout(scene, braking, frames, NO_FILTER, history=past).metrics["hc"].value == 0.0
    # a scene built without a past scores HC 1 by default
    bare = build_scene(
        lanes=scene.map.lanes,
        polygons=scene.map.polygons,
        route_lane_ids=scene.map.route_lane_ids,
        ego_pose=[0.0, 0.0, 0.0],
        ego_velocity=[10.0, 0.0],
    )
    assert not bare.ego.has_history
    assert score_rollout(bare, braking, frames, NO_FILTER).metrics["hc"].value == 1.0
    with pytest.raises(TrajectoryError, match="history"):
        score_rollout(scene, braking, frames, NO_FILTER, history=np.zeros((14, 3)))


def test_lane_polygons_replace_centreline_and_width():
    # Connector 'c' spans x = 12 ... 22 by its centreline; its own polygon reaches back to x = 2. The standing ego's
    # box (x = -1.127 ... 4.049) touches that polygon, which is red: TLC 0, and 1 with the swept-width lane.
    base = corridor_map(connector_at=(12.0, 22.0))
    polygon = np.array([[2.0, -2.0], [22.0, -2.0], [22.0, 2.0], [2.0, 2.0]])
    lanes = tuple(Lane(**{**ln.__dict__, "polygon": polygon}) if ln.id == "c" else ln for ln in base.lanes)
    standing = line_states(0.0, 0.0)
    for lanes_, expected in ((base.lanes, 1.0), (lanes, 0.0)):
        scene = make_scene(scene_map=type(base)(lanes_, base.polygons, base.route_lane_ids), lights=(red_light(),))
        assert score_rollout(scene, standing, _replay(scene, standing), NO_FILTER).values["tlc"] == expected


def test_pdm_closed_centreline_given_directly():
    scene = make_scene()
    states = line_states(0.0, 10.0)
    frames = _replay(scene, states)
    assert score_rollout(scene, states, frames, NO_FILTER).values["lk"] == 1.0
    shifted = np.array([[-100.0, 1.0], [300.0, 1.0]])  # 1 m to the left: 1.0 > 0.5 m for 41 samples
    result = score_rollout(scene, states, frames, NO_FILTER, centerline=shifted)
    assert result.values["lk"] == 0.0 and result.metrics["lk"].first_step == 19  # the 20th sample over the limit
    with pytest.raises(ValueError, match="centerline"):
        score_rollout(scene, states, frames, NO_FILTER, centerline=np.zeros((1, 2)))


def test_traffic_lights_at_10hz_are_read_step_by_step():
    # Red only from 1.2 to 1.4 s: a 10 Hz light catches the standing ego inside the connector; sampled at 2 Hz
    # (..., 1.0, 1.5, ...) the same light is never red.
    scene_map = corridor_map(connector_at=(-10.0, 10.0))
    states_10hz = np.full(AGENT_NUM_SAMPLES, int(TrafficLightState.GREEN), dtype=np.int8)
    states_10hz[AGENT_T0_INDEX + 12 : AGENT_T0_INDEX + 15] = int(TrafficLightState.RED)
    light_10hz = TrafficLight("L0", ("c",), states_10hz)
    light_2hz = TrafficLight("L0", ("c",), states_10hz[::5][:12])
    standing = line_states(0.0, 0.0)
    for light, expected in ((light_10hz, 0.0), (light_2hz, 1.0)):
        scene = make_scene(scene_map=scene_map, lights=(light,))
        result = score_rollout(scene, standing, _replay(scene, standing), NO_FILTER)
        assert result.values["tlc"] == expected
    assert list(light_10hz.states_at_steps(np.array([11, 12, 14, 15]))) == [int(TrafficLightState.GREEN)] + [
        int(TrafficLightState.RED)
    ] * 2 + [int(TrafficLightState.GREEN)]
    assert list(light_2hz.states_at_steps(np.array([-15, -1, 0, 4, 5, 40, 99]))) == list(
        light_2hz.states[[0, 2, 3, 3, 4, 11, 11]]
    )
    with pytest.raises(ValueError, match="12 states at 2 Hz or 56 at 10 Hz"):
        TrafficLight("bad", ("c",), np.zeros(41, dtype=np.int8))


def test_object_velocity_as_a_vector_not_along_the_heading():
    # A car crabbing along +x at 3 m/s with its heading across the road (pi / 2) closes on the ego (1 m/s) from
    # behind. NAVSIM reads |v| = 3 m/s: an active track hitting the rear, not at fault (NC 1). Its speed along the
    # heading would be 0: a stopped track, at fault (NC 0) - the case a speed-only input gets wrong.
    scene = make_scene()
    ego = line_states(0.0, 1.0)
    t = np.arange(41) * 0.1
    x, y, heading = (-6.0 + 3.0 * t)[None], np.zeros((1, 41)), np.full((1, 41), np.pi / 2)
    velocity = np.stack([np.full((1, 41), 3.0), np.zeros((1, 41))], axis=-1)
    moving = object_frames(["car"], ["vehicle"], [4.5], [2.0], x, y, heading, velocity_xy=velocity)
    assert moving.speed == pytest.approx(np.full((1, 41), 3.0))
    assert score_rollout(scene, ego, moving, NO_FILTER).values["nc"] == 1.0
    along_heading = object_frames(["car"], ["vehicle"], [4.5], [2.0], x, y, heading, speed=np.zeros((1, 41)))
    assert score_rollout(scene, ego, along_heading, NO_FILTER).values["nc"] == 0.0
    with pytest.raises(ValueError, match="exactly one of speed"):
        object_frames(["car"], ["vehicle"], [4.5], [2.0], x, y, heading)
    tracks = object_tracks(["car"], ["vehicle"], [4.5], [2.0], x, y, heading, velocity_xy=velocity)
    assert tracks.x.shape == (1, AGENT_NUM_SAMPLES) and not tracks.valid[0, :AGENT_T0_INDEX].any()


def test_hc_and_ec_evidence_reach_the_scene_score():
    scene = make_scene()
    states = line_states(0.0, 10.0)
    result = score_rollout(
        scene, states, _replay(scene, states), NO_FILTER, previous_states=line_states(-5.0, 10.0), previous_offset_s=0.5
    )
    assert set(result.metrics["ec"].evidence["rms"]) == {"accel", "jerk", "yaw_rate", "yaw_accel"}
    assert result.metrics["ec"].evidence["rms"]["accel"] == pytest.approx(0.0, abs=1e-8)
    assert result.metrics["hc"].evidence["signals"]["yaw_rate"].shape == (14 + 41,)


def test_build_scene_names_bad_input():
    scene = make_scene()
    with pytest.raises(ValueError, match="map.route_lane_ids: expected ids of lanes in map.lanes, got 'nope'"):
        build_scene(lanes=scene.map.lanes, polygons=scene.map.polygons, route_lane_ids=["nope"], ego_pose=[0, 0, 0])
    for pose_rows, named in ((17, "pose"), (4, "velocity")):  # too long a past; a past of 4 poses but 16 speeds
        with pytest.raises(ValueError, match=rf"history\['{named}'\]: expected shape \(P, \d\)"):
            build_scene(
                lanes=scene.map.lanes,
                polygons=scene.map.polygons,
                route_lane_ids=["a"],
                ego_pose=[0, 0, 0],
                history={
                    "pose": np.zeros((pose_rows, 3)),
                    "velocity": np.zeros((16, 2)),
                    "acceleration": np.zeros((16, 2)),
                },
            )
    bare = build_scene(lanes=scene.map.lanes, polygons=scene.map.polygons, route_lane_ids=["a"], ego_pose=[0, 0, 0])
    with pytest.raises(ValueError, match="no expert future"):
        score_plan(bare, np.zeros((8, 3)), ScoringOptions(human_filter=True))
    assert score_plan(bare, np.zeros((8, 3)))[0].human is None  # auto: no future, no filter


def test_the_scored_box_is_the_scenes_footprint():
    """The corridor's roadblock spans y in [-2, 2] m. An ego driving straight along y = 0.9 m: NAVSIM's Pacifica
    (half width 1.1485 m) reaches y = 2.0485 m, past the edge: DAC 0; the Argoverse 2 Fusion (half width 0.926 m)
    reaches 1.826 m: DAC 1. The traffic sees the same box: an object a long ego box overlaps at t = 0 is dropped."""
    from evalkit.core.scene import PACIFICA, EgoFootprint

    scene = make_scene()
    plan = np.column_stack([np.arange(1, 9) * 4.0, np.zeros(8), np.zeros(8)])
    kwargs = dict(lanes=scene.map.lanes, polygons=scene.map.polygons, route_lane_ids=["a"], ego_velocity=(8.0, 0.0))
    fusion = EgoFootprint(4.872, 1.852, 1.425)
    wide = build_scene(**kwargs, ego_pose=[0.0, 0.9, 0.0])
    narrow = build_scene(**kwargs, ego_pose=[0.0, 0.9, 0.0], ego_footprint=fusion)
    assert wide.ego.footprint is PACIFICA
    assert score_plan(wide, plan, NO_FILTER)[0].metrics["dac"].value == 0.0
    assert score_plan(narrow, plan, NO_FILTER)[0].metrics["dac"].value == 1.0
    # a 12 m long box (a bus's) at the same rear axle reaches 1.461 + 6 = 7.461 m ahead, where a parked car whose
    # rear is 6.5 m ahead stands: NC 0 at t = 0; the Pacifica's front (4.049 m) is 2.45 m short of it
    parked = object_tracks(
        ["p"],
        ["vehicle"],
        [4.0],
        [1.8],
        np.full((1, 41), 8.5),
        np.zeros((1, 41)),
        np.zeros((1, 41)),
        speed=np.zeros((1, 41)),
    )
    stop = np.zeros((8, 3))
    bus = EgoFootprint(12.0, 2.5, 1.461)
    short = build_scene(**{**kwargs, "ego_velocity": (0.0, 0.0)}, ego_pose=[0.0, 0.0, 0.0], objects=parked)
    long_ = build_scene(
        **{**kwargs, "ego_velocity": (0.0, 0.0)}, ego_pose=[0.0, 0.0, 0.0], objects=parked, ego_footprint=bus
    )
    assert score_plan(short, stop, NO_FILTER)[0].metrics["nc"].value == 1.0
    # log replay drops an object the ego box overlaps at t = 0 (NAVSIM's rule), so the long box sees no car at all
    frames = log_replay(TrafficInput.from_scene(long_), np.zeros((41, 11)))
    assert frames.ids == () and TrafficInput.from_scene(long_).ego_footprint == bus


def test_a_shorter_past_gives_hc_over_what_it_holds():
    """A past of P samples at 10 Hz ending at t = 0: HC reads its 2 Hz samples back from 0 s, interpolated at 0.1 s,
    the last dropped (NAVSIM's construction, over less time). P = 8: samples 2 and 7 (-0.5 s, 0 s), so 4 states
    at -0.5 ... -0.2 s; under 6 samples (0.5 s) there is no past and HC is 1."""
    scene = make_scene()
    kwargs = dict(lanes=scene.map.lanes, polygons=scene.map.polygons, route_lane_ids=["a"])
    plan = np.column_stack([np.arange(1, 9) * 5.0, np.zeros(8), np.zeros(8)])  # 10 m/s, steady

    def past(samples: int, braking_mps2: float) -> dict:
        t = (np.arange(samples) - (samples - 1)) * 0.1
        v = 10.0 - braking_mps2 * t  # braking hard until t = 0, then the plan holds 10 m/s
        x = 10.0 * t - 0.5 * braking_mps2 * t**2
        zeros = np.zeros(samples)
        return {
            "pose": np.column_stack([x, zeros, zeros]),
            "velocity": np.column_stack([v, zeros]),
            "acceleration": np.column_stack([np.full(samples, -braking_mps2), zeros]),
        }

    def hc(samples: int, braking: float):
        built = build_scene(
            **kwargs, ego_pose=[0.0, 0.0, 0.0], ego_velocity=(10.0, 0.0), history=past(samples, braking)
        )
        return score_plan(built, plan, NO_FILTER)[0].metrics["hc"]

    assert hc(8, 0.0).value == 1.0 and hc(8, 0.0).evidence["history_samples"] == 4
    assert hc(16, 0.0).evidence["history_samples"] == 14
    assert hc(8, 6.0).value == 0.0  # -6 m/s^2 then 0: past lon_accel's -4.05 bound and a jerk step
    assert hc(5, 6.0).value == 1.0 and hc(5, 6.0).detail == "no history"
