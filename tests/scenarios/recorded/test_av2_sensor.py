"""The Argoverse 2 sensor-log reader: its rules on a fixture with known answers, the shared real log, damaged files."""

import numpy as np
import pytest

from evalkit.core.types import AgentType
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.scenarios.recorded.av2 import SourceError
from evalkit.scenarios.recorded.av2_sensor import log_folders, read_log, yaw_of
from evalkit.scenarios.recorded.frames import one_stage_scenes
from tests.scenarios.recorded.fixtures import SHARED, write_av2_sensor


@pytest.fixture()
def log(tmp_path):
    (folder,) = log_folders(write_av2_sensor(tmp_path / "log-1"))
    return read_log(folder)


def test_quaternion_yaw():
    assert yaw_of(np.cos(0.3), 0.0, 0.0, np.sin(0.3)) == pytest.approx(0.6)


def test_the_ego_is_resampled_to_10_hz(log):
    assert log.num_samples == 100 and log.ego_valid.all()  # sweeps over 9.9 s
    assert log.ego_pose[:, 0] == pytest.approx(100.0)
    assert log.ego_pose[:, 1] == pytest.approx(200.0 + 5.0 * log.times_s, abs=2e-3)  # the step's sweep, 0.3 ms off
    assert log.ego_pose[:, 2] == pytest.approx(np.pi / 2)


def test_annotations_move_from_the_ego_frame_into_the_city(log):
    by_id = {oid: i for i, oid in enumerate(log.objects.ids)}
    car, cone, dog = by_id["car"], by_id["cone"], by_id["dog"]
    assert log.objects.x[car] == pytest.approx(100.0) and log.objects.y[car] == pytest.approx(log.ego_pose[:, 1] + 10.0)
    assert log.objects.heading[car] == pytest.approx(np.pi / 2)
    assert log.objects.x[cone] == pytest.approx(98.0) and log.objects.y[cone] == pytest.approx(260.0)
    assert log.objects.speed[cone] == pytest.approx(0.0, abs=1e-6)
    # each step holds its sweep's positions, up to 0.3 ms away: 5 m/s +- 0.15 %
    assert log.objects.speed[car, 5:-5] == pytest.approx(5.0, rel=2e-3)
    assert (log.objects.length_m[car], log.objects.width_m[car]) == (4.6, 1.9)
    assert log.objects.types[cone] is AgentType.TRAFFIC_CONE and log.objects.types[dog] is AgentType.GENERIC_OBJECT
    assert any("DOG" in note for note in log.notes)


def test_the_logged_driver_scores_clean_and_a_swerve_does_not(log):
    scene = next(s for s in one_stage_scenes(log, "fix") if s.identity.role.value == "single")
    human, _ = score_plan(scene, scene.ego.future_poses, ScoringOptions(traffic="log", human_filter=False))
    assert all(human.values[m] == 1.0 for m in ("nc", "dac", "ddc", "tlc")), human.values
    t = 0.5 * np.arange(1, 9)
    into_the_car = np.column_stack([7.0 * t, np.zeros(8), np.zeros(8)])  # faster than the car 10 m ahead
    crash, _ = score_plan(scene, into_the_car, ScoringOptions(traffic="log", human_filter=False))
    assert crash.values["nc"] == 0.0


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared real sample is not beside the project")
def test_the_shared_sensor_log():
    (folder,) = log_folders(SHARED / "av2-sensor")
    log = read_log(folder)
    assert (log.num_samples, log.objects.num_objects) == (156, 146)
    scenes = one_stage_scenes(log, "shared", stride_s=1.0)
    assert len(scenes) == 20
    for scene in scenes[::2]:
        result, _ = score_plan(scene, scene.ego.future_poses, ScoringOptions(traffic="log", human_filter=False))
        assert all(result.values[m] == 1.0 for m in ("nc", "dac", "ddc", "tlc")), result.values


def test_damaged_logs_name_the_file(tmp_path):
    folder = write_av2_sensor(tmp_path / "log-2")
    (folder / "city_SE3_egovehicle.feather").write_bytes(b"not feather")
    with pytest.raises(SourceError, match="city_SE3_egovehicle.feather: not an Argoverse 2 table"):
        read_log(folder)
    (folder / "city_SE3_egovehicle.feather").unlink()
    with pytest.raises(SourceError, match="city_SE3_egovehicle.feather: missing"):
        read_log(folder)
    with pytest.raises(SourceError, match="no Argoverse 2 sensor log"):
        log_folders(tmp_path / "nothing-here")
