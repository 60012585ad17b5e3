"""The CommonRoad reader: every rule of its module on fixtures with known answers (2020a and 2018b, lights, a
stopping ego, a pedestrian, a static obstacle, another time step), the shared NGSIM recording, and damaged files."""

import numpy as np
import pytest

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M
from evalkit.core.scene import EgoFootprint
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.scenarios.recorded.av2 import SourceError
from evalkit.scenarios.recorded.commonroad import read_scenario
from evalkit.scenarios.recorded.frames import one_stage_scenes
from tests.scenarios.recorded.fixtures import SHARED, write_commonroad


@pytest.fixture()
def log(tmp_path):
    (only,) = read_scenario(write_commonroad(tmp_path / "fix.xml"))
    return only


def test_the_ego_objects_and_sizes(log, tmp_path):
    assert log.ego_id == "100" and log.num_samples == 101
    assert log.ego_pose[0, 0] == pytest.approx(-5.0 - 1.461 - 2.25 - 16.0 - 4.0 - EGO_REAR_AXLE_TO_CENTER_M)
    assert log.ego_velocity[0] == pytest.approx([8.0, 0.0])
    by_id = {oid: i for i, oid in enumerate(log.objects.ids)}
    walker, parked = by_id["200"], by_id["300"]
    assert log.objects.types[walker] is AgentType.PEDESTRIAN and log.objects.length_m[walker] == pytest.approx(0.8)
    assert log.objects.types[parked] is AgentType.VEHICLE and log.objects.valid[parked].all()
    assert (log.objects.length_m[parked], log.objects.speed[parked].max()) == (4.4, 0.0)
    # the recorded car is the scored box: its rectangle, centred where the recorded one was
    assert log.ego_footprint == EgoFootprint(4.5, 1.8, EGO_REAR_AXLE_TO_CENTER_M)


def test_the_map_speed_limits_and_lights(log):
    lanes = {lane.id: lane for lane in log.lanes}
    assert lanes["1"].speed_limit_mps == pytest.approx(13.89) and lanes["2"].speed_limit_mps == 15.0
    assert lanes["2"].is_connector and lanes["1"].roadblock_id != lanes["3"].roadblock_id  # 3 runs the other way
    (light,) = log.lights
    assert light.lane_ids == ("2",)  # the light on lanelet 1 governs the junction past its stop line
    assert light.states[59] == TrafficLightState.RED and light.states[60] == TrafficLightState.GREEN
    assert sorted(p.kind.value for p in log.polygons) == ["intersection", "roadblock", "roadblock"]


def test_a_red_light_is_scored(log):
    """The logged ego waits at the red line (TLC 1); a plan that keeps going enters the red connector (TLC 0)."""
    scene = next(s for s in one_stage_scenes(log, "fix", stride_s=0.5) if s.identity.role.value == "single")
    assert scene.extras["step"] == 20 and scene.traffic_lights[0].lane_ids == ("2",)
    human, _ = score_plan(scene, scene.ego.future_poses, ScoringOptions(traffic="log", human_filter=False))
    assert human.values["tlc"] == 1.0 and human.values["nc"] == 1.0
    t = 0.5 * np.arange(1, 9)
    go = np.column_stack([8.0 * t, np.zeros(8), np.zeros(8)])
    ran, _ = score_plan(scene, go, ScoringOptions(traffic="log", human_filter=False))
    assert ran.values["tlc"] == 0.0


def test_another_time_step_is_resampled_to_10_hz(tmp_path):
    """States 0.2 s apart: the 10 Hz samples between two of them lie halfway (linear in time)."""
    (log,) = read_scenario(write_commonroad(tmp_path / "coarse.xml", dt_s=0.2, steps=50))
    assert log.num_samples == 101 and log.ego_valid.all()
    x = log.ego_pose[:, 0]
    assert x[1:-1:2] == pytest.approx((x[0:-2:2] + x[2::2]) / 2)
    assert log.lights[0].states[59] == TrafficLightState.RED and log.lights[0].states[60] == TrafficLightState.GREEN


def test_the_2018b_format(tmp_path):
    (log,) = read_scenario(write_commonroad(tmp_path / "old.xml", version="2018b"))
    assert {lane.id: lane.speed_limit_mps for lane in log.lanes} == {"1": pytest.approx(13.89), "2": 15.0}
    assert log.lights == () and any("no traffic lights" in note for note in log.notes)


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared real sample is not beside the project")
def test_the_shared_ngsim_recording():
    path = SHARED / "commonroad" / "USA_US101-4_1_T-1.xml"
    logs = read_scenario(path)
    assert len(logs) == 11 and all(lg.num_samples == 101 for lg in logs)  # every car that covers 6 s
    (one,) = read_scenario(path, ego="451")
    assert one.ego_valid.all() and "451" not in one.objects.ids
    with pytest.raises(SourceError, match="no obstacle '9999'"):
        read_scenario(path, ego="9999")


@pytest.mark.parametrize(
    "text, message",
    [
        ("<commonRoad", "not a readable XML file"),
        (
            '<commonRoad commonRoadVersion="2017a" timeStepSize="0.1"/>',
            "format '2017a'; expected <commonRoad> of format 2018b or 2020a",
        ),
        ('<commonRoad commonRoadVersion="2020a" timeStepSize="0"/>', "timeStepSize '0'"),
        (
            '<commonRoad commonRoadVersion="2020a" timeStepSize="0.1"><dynamicObstacle id="1"><type>car</type>'
            "<shape><rectangle><length>4</length><width>2</width></rectangle></shape></dynamicObstacle></commonRoad>",
            "obstacle 1: no <initialState>",
        ),
    ],
)
def test_damaged_files_name_the_file_and_the_fault(tmp_path, text, message):
    path = tmp_path / "bad.xml"
    path.write_text(text)
    with pytest.raises(SourceError, match=f"{path}.*{message}".replace("(", r"\(").replace("[", r"\[")):
        read_scenario(path)
