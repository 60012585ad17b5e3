"""Each sub-metric on hand-built scenes: one pass and one fail, expected values worked out from the spec."""

import numpy as np
import pytest

from evalkit.core import constants as C
from evalkit.core.scene import Lane, MapPolygon, PolygonKind, SceneMap
from evalkit.core.types import AgentType
from evalkit.core.types import StateIndex as S
from evalkit.metrics.comfort import extended_comfort, history_series
from evalkit.metrics.compliance import LK_RUN_STEPS
from tests.helpers import (
    agents_from,
    constant_speed_track,
    corridor_map,
    ego_log,
    line_states,
    make_scene,
    red_light,
    score,
    two_lane_map,
)

FRONT = C.EGO_REAR_AXLE_TO_FRONT_M  # 4.049 m ahead of the rear axle


# --- NC ----------------------------------------------------------------------------------------------
def test_nc_is_one_without_contact_and_zero_for_driving_into_a_stopped_car():
    car = ("car", AgentType.VEHICLE, 4.0, 2.0, constant_speed_track(30.0, 0.0))
    scene = make_scene(agents=agents_from([car]))
    clear = score(make_scene(), line_states(0.0, 10.0))
    assert clear.metrics["nc"].value == 1.0
    # front bumper reaches the car's rear (x = 28) once 10 m/s x t >= 28 - 4.049: at step 24 (t = 2.4 s)
    hit = score(scene, line_states(0.0, 10.0)).metrics["nc"]
    assert hit.value == 0.0 and hit.object_id == "car"
    assert hit.first_step == int(np.ceil((28.0 - FRONT) / 1.0))
    assert hit.detail == "stopped_track"


def test_nc_is_half_for_a_cone():
    cone = ("cone", AgentType.TRAFFIC_CONE, 0.5, 0.5, constant_speed_track(20.0, 0.0))
    result = score(make_scene(agents=agents_from([cone])), line_states(0.0, 10.0)).metrics["nc"]
    assert result.value == 0.5 and result.object_id == "cone"


def test_nc_not_at_fault_when_rear_ended_or_stopped():
    follower = ("f", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(-8.0, 12.0))  # closes at 7 m/s from behind
    moving = score(make_scene(agents=agents_from([follower])), line_states(0.0, 5.0)).metrics["nc"]
    assert moving.value == 1.0  # active rear: the follower's fault
    standing = score(make_scene(agents=agents_from([follower])), line_states(0.0, 0.0)).metrics["nc"]
    assert standing.value == 1.0  # stopped ego


def test_nc_stopped_track_reads_the_first_frame_of_the_object():
    x, y, h, v = constant_speed_track(-8.0, 12.0)
    v = v.copy()
    from tests.helpers import T0

    v[T0] = 0.0  # reported standing still at t = 0, then rams the ego from behind (spec §10.1)
    rammer = ("r", AgentType.VEHICLE, 4.5, 2.0, (x, y, h, v))
    assert score(make_scene(agents=agents_from([rammer])), line_states(0.0, 5.0)).metrics["nc"].value == 0.0


def test_nc_lateral_contact_is_at_fault_only_when_straddling_lanes():
    # a vehicle in the neighbouring lane drifts into the ego's side
    t = np.arange(56) * 0.1 - 1.5
    side = (
        "s",
        AgentType.VEHICLE,
        4.5,
        2.0,
        (0.5 + 8.0 * t, 3.6 - 0.4 * np.maximum(t, 0), np.zeros(56), np.full(56, 8.0)),
    )
    in_lane = score(make_scene(scene_map=two_lane_map(), agents=agents_from([side])), line_states(0.0, 8.0)).metrics[
        "nc"
    ]
    assert in_lane.value == 1.0
    straddling = score(
        make_scene(scene_map=two_lane_map(), agents=agents_from([side])), line_states(0.0, 8.0, y=1.2)
    ).metrics["nc"]
    assert straddling.value == 0.0 and straddling.detail == "active_lateral"


# --- DAC ---------------------------------------------------------------------------------------------
def test_dac_on_road_and_off_road():
    assert score(make_scene(), line_states(0.0, 10.0)).metrics["dac"].value == 1.0
    # half-width 1.1485 m: a rear axle at y = 0.9 puts the left corners at 2.05 m, beyond the 2 m road edge
    off = score(make_scene(), line_states(0.0, 10.0, y=0.9)).metrics["dac"]
    assert off.value == 0.0 and off.first_step == 0


def test_dac_lane_connector_alone_is_not_drivable():
    lanes = (
        Lane("a", np.array([[-100.0, 0.0], [50.0, 0.0]]), 4.0, 15.0, False, "rb", successors=("c",)),
        Lane("c", np.array([[50.0, 0.0], [90.0, 0.0]]), 4.0, 15.0, True, "rbc", predecessors=("a",)),
    )
    polys = (
        MapPolygon("rb", PolygonKind.ROADBLOCK, np.array([[-100.0, -2.0], [50.0, -2.0], [50.0, 2.0], [-100.0, 2.0]])),
    )
    scene = make_scene(scene_map=SceneMap(lanes, polys, ("a", "c")))
    result = score(scene, line_states(0.0, 15.0)).metrics["dac"]
    assert result.value == 0.0  # the front corners pass x = 50 at step 31 (45.95 m travelled by the rear axle)
    assert result.first_step == int(np.floor((50.0 - FRONT) / 1.5)) + 1


# --- DDC ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("speed, expected", [(1.7, 1.0), (3.5, 0.5), (6.0, 0.0)])
def test_ddc_thresholds_on_a_window_of_eleven_displacements(speed, expected):
    # The ego drives entirely in the oncoming lane 'l' (off route); the largest 11-term window holds
    # 11 x speed x 0.1 m: 1.87 m (< 2 -> 1), 3.85 m (< 6 -> 0.5), 6.6 m (-> 0).
    result = score(make_scene(scene_map=two_lane_map()), line_states(0.0, speed, y=4.0)).metrics["ddc"]
    assert result.value == expected


def test_ddc_is_one_on_route():
    assert score(make_scene(scene_map=two_lane_map()), line_states(0.0, 10.0)).metrics["ddc"].value == 1.0


# --- TLC ---------------------------------------------------------------------------------------------
def test_tlc_red_connector_on_route():
    scene_map = corridor_map(connector_at=(30.0, 50.0))
    red = score(make_scene(scene_map=scene_map, lights=[red_light()]), line_states(0.0, 10.0)).metrics["tlc"]
    # the front bumper touches the connector at x = 30 when 10 t >= 30 - 4.049 -> step 26
    assert red.value == 0.0 and red.first_step == int(np.ceil((30.0 - FRONT) / 1.0))
    green = score(make_scene(scene_map=scene_map, lights=[red_light(state=0)]), line_states(0.0, 10.0)).metrics["tlc"]
    assert green.value == 1.0
    stopped = score(make_scene(scene_map=scene_map, lights=[red_light()]), line_states(0.0, 0.0)).metrics["tlc"]
    assert stopped.value == 1.0


def test_tlc_ignores_a_red_connector_off_the_route():
    m = corridor_map(connector_at=(30.0, 50.0))
    off_route = SceneMap(m.lanes, m.polygons, ("a", "b"))
    assert (
        score(make_scene(scene_map=off_route, lights=[red_light()]), line_states(0.0, 10.0)).metrics["tlc"].value == 1.0
    )


# --- TTC ---------------------------------------------------------------------------------------------
def test_ttc_projection_offsets_and_evaluated_steps():
    # A car standing with its rear at x = gap. The ego at 10 m/s is projected up to 0.9 s (9 m) ahead at steps
    # 0 ... 31, so the last front-bumper reach is 4.049 + 31 + 9 = 44.05 m.
    def ttc(gap):
        car = ("car", AgentType.VEHICLE, 4.0, 2.0, constant_speed_track(gap + 2.0, 0.0))
        return score(make_scene(agents=agents_from([car])), line_states(0.0, 10.0)).metrics["ttc"]

    assert ttc(44.0).value == 0.0 and ttc(44.0).first_step == 31
    assert ttc(44.2).value == 1.0  # reachable only from step 32, which TTC does not evaluate
    near = ttc(20.0)
    assert near.value == 0.0 and near.first_step == int(np.ceil(20.0 - FRONT - 9.0))


def test_ttc_ignores_an_object_passing_beside():
    beside = ("b", AgentType.VEHICLE, 4.5, 2.0, constant_speed_track(0.0, 10.0, y=4.0))
    assert (
        score(make_scene(scene_map=two_lane_map(), agents=agents_from([beside])), line_states(0.0, 10.0))
        .metrics["ttc"]
        .value
        == 1.0
    )


# --- LK ----------------------------------------------------------------------------------------------
def test_lk_needs_twenty_consecutive_samples_beyond_half_a_metre():
    def lk(offset_steps):
        states = line_states(0.0, 10.0)
        states[:offset_steps, S.Y] = 0.6
        return score(make_scene(), states).metrics["lk"]

    assert lk(LK_RUN_STEPS - 1).value == 1.0
    fail = lk(LK_RUN_STEPS)
    assert fail.value == 0.0 and fail.first_step == LK_RUN_STEPS - 1


def test_a_lane_change_gives_lk_zero():
    states = line_states(0.0, 10.0)
    t = np.arange(41) * 0.1
    states[:, S.Y] = np.clip((t - 0.5) / 1.5, 0.0, 1.0) * 4.0  # into the left lane within 2 s, then stays
    states[:, S.HEADING] = np.gradient(states[:, S.Y], 0.1) / 10.0
    result = score(make_scene(scene_map=two_lane_map()), states).metrics["lk"]
    assert result.value == 0.0


def test_lk_skips_intersection_samples_without_resetting():
    # spec §10.10: 11 samples offset before an intersection plus 10 after make a run of 21
    scene_map = corridor_map(connector_at=(12.0, 22.0))
    states = line_states(0.0, 10.0)
    states[:, S.Y] = 0.6
    result = score(make_scene(scene_map=scene_map), states).metrics["lk"]
    assert result.value == 0.0 and result.first_step > LK_RUN_STEPS - 1


# --- HC ----------------------------------------------------------------------------------------------
def test_hc_smooth_driving_passes_and_hard_braking_fails():
    ego = ego_log(10.0)
    history = history_series(ego.history_pose, ego.history_velocity, ego.history_acceleration)
    assert history.shape == (14, 11)
    assert score(make_scene(), line_states(0.0, 10.0), history).metrics["hc"].value == 1.0
    braking = line_states(0.0, 10.0, accel=-6.0)
    result = score(make_scene(), braking, history).metrics["hc"]
    assert result.value == 0.0 and "lon_accel" in result.detail
    assert score(make_scene(), braking, None).metrics["hc"].value == 1.0  # no history: HC = 1


# --- EC ----------------------------------------------------------------------------------------------
def test_ec_compares_36_shared_samples():
    current = line_states(5.0, 10.0)
    previous = line_states(0.0, 10.0)
    same = extended_comfort(current, previous, 0.5)
    assert same.value == 1.0 and "36 samples" in same.detail
    braking = line_states(5.0, 10.0, accel=-3.0)
    braking[:, S.ACCELERATION_X] = np.where(np.arange(41) > 10, -3.0, 0.0)
    assert extended_comfort(braking, previous, 0.5).value == 0.0
    assert not extended_comfort(current, None, None).valid
    assert not extended_comfort(current, previous, 0.6).valid


def _constant_accel_pair(accel_current):
    """Two rollouts whose only EC feature that differs is the acceleration magnitude: the current plan at a
    constant ``accel_current`` [m/s^2], the previous at 0. Savitzky-Golay keeps a constant, so by hand the RMS of
    the difference is |round(accel_current, 8)|, jerk and yaw features are 0."""
    current, previous = line_states(0.0, 10.0), line_states(0.0, 10.0)
    current[:, S.ACCELERATION_X] = accel_current
    previous[:, S.ACCELERATION_X] = 0.0
    return current, previous


def test_ec_rounds_features_to_eight_decimals_before_the_rms():
    # NAVSIM rounds every EC feature to 8 decimals (np.round(..., 8)) and takes the RMS of the rounded series
    # (checked against pdm_comfort_metrics.extract_features / ego_is_two_frame_extended_comfort, main @ 0a380a9).
    # 0.700000004 rounds to 0.7: RMS 0.7 <= 0.7 passes, though unrounded it would be 4e-9 above the limit.
    current, previous = _constant_accel_pair(0.700000004)
    on_limit = extended_comfort(current, previous, 0.5)
    assert on_limit.evidence["rms"]["accel"] == pytest.approx(0.7, abs=1e-12)
    assert on_limit.value == 1.0 and on_limit.evidence["samples"] == 36
    # 0.700000006 rounds to 0.70000001: 1e-8 above the limit, EC fails.
    current, previous = _constant_accel_pair(0.700000006)
    above = extended_comfort(current, previous, 0.5)
    assert above.evidence["rms"]["accel"] == pytest.approx(0.70000001, abs=1e-12)
    assert above.value == 0.0 and "accel rms" in above.detail
    assert set(above.evidence["rms"]) == {"accel", "jerk", "yaw_rate", "yaw_accel"}
    assert above.evidence["rms"]["jerk"] == pytest.approx(0.0, abs=1e-8)


def test_hc_evidence_holds_the_filtered_signals_it_bounds():
    ego = ego_log(10.0)
    history = history_series(ego.history_pose, ego.history_velocity, ego.history_acceleration)
    result = score(make_scene(), line_states(0.0, 10.0, accel=-6.0), history).metrics["hc"]
    signals = result.evidence["signals"]
    assert set(signals) == {"lon_accel", "lat_accel", "jerk", "lon_jerk", "yaw_accel", "yaw_rate"}
    assert signals["lon_accel"].shape == (14 + 41,) and signals["lon_accel"].min() < -4.05  # why it failed


# --- EP ----------------------------------------------------------------------------------------------
def test_stopping_in_place_keeps_every_multiplier_and_makes_no_progress():
    car = ("car", AgentType.VEHICLE, 4.0, 2.0, constant_speed_track(60.0, 8.0))
    result = score(make_scene(agents=agents_from([car])), line_states(0.0, 0.0))
    assert [result.metrics[m].value for m in ("nc", "dac", "ddc", "tlc")] == [1.0, 1.0, 1.0, 1.0]
    assert result.progress_m == pytest.approx(0.0)
    moving = score(make_scene(), line_states(0.0, 10.0))
    assert moving.progress_m == pytest.approx(40.0, abs=1e-6)


# --- behaviours confirmed by running NAVSIM's scorer (spec §10) -------------------------------------
def _oncoming(x0, speed):
    """A car driving towards -x (heading pi) from x0 at t = 0."""
    x, y, h, v = constant_speed_track(x0, speed, heading=np.pi)
    return ("car", AgentType.VEHICLE, 4.5, 2.0, (x, y, h, v))


def test_nc_ignore_list_forgives_a_later_frontal_contact():
    # The car backs into the standing ego (stopped-ego contact, not at fault, token ignored); afterwards the ego
    # drives into it front first, which no longer counts (§10.4).
    scene = make_scene(agents=agents_from([_oncoming(8.0, 1.0)]))
    states = line_states(0.0, 0.0)
    t = np.arange(41) * 0.1
    states[:, S.VELOCITY_X] = np.where(t >= 2.0, 3.0, 0.0)
    states[:, S.X] = np.concatenate([[0.0], np.cumsum(states[:-1, S.VELOCITY_X] * 0.1)])
    assert score(scene, states).metrics["nc"].value == 1.0
    moving_from_start = line_states(0.0, 0.5)
    assert score(scene, moving_from_start).metrics["nc"].value == 0.0  # first contact is active-front


def test_two_stopped_thresholds():
    # §10.5: at 0.03 m/s a head-on hit is NC 1 (stopped ego <= 0.05 m/s) but TTC 0 (TTC skips only < 5e-3 m/s);
    # standing exactly still, both are 1.
    scene = make_scene(agents=agents_from([_oncoming(20.0, 5.0)]))
    creeping = score(scene, line_states(0.0, 0.03)).metrics
    assert creeping["nc"].value == 1.0 and creeping["ttc"].value == 0.0
    still = score(scene, line_states(0.0, 0.0)).metrics
    assert still["nc"].value == 1.0 and still["ttc"].value == 1.0


def test_leaving_the_road_counts_against_driving_direction_too():
    # §10.6: off every on-route lane, the distance accumulates in DDC as well: DAC 0 and DDC 0 together.
    result = score(make_scene(), line_states(0.0, 8.0, y=6.0)).metrics
    assert result["dac"].value == 0.0 and result["ddc"].value == 0.0
