import numpy as np
import pytest

from evalkit.core.types import AgentType, TrajectoryError
from metrics.api import ScoringOptions, score_plan, score_rollout
from metrics.context import map_layers
from metrics.epdms import METRIC_NAMES, epdms
from metrics.pdm_closed import pdm_closed
from scenarios.schema import load_scene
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
