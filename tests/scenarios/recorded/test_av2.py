"""The Argoverse 2 reader: every rule of its module on a fixture with known answers, the shared real sample, and
damaged files."""

import numpy as np
import pytest

from evalkit.core.scene import PolygonKind
from evalkit.core.types import AgentType
from evalkit.metrics.api import ScoringOptions, score_plan
from evalkit.scenarios.recorded.av2 import SourceError, read_scenario, scenario_files
from evalkit.scenarios.recorded.frames import one_stage_scenes
from evalkit.scenarios.recorded.log import ARGO_FUSION
from tests.scenarios.recorded.fixtures import SHARED, write_av2


@pytest.fixture()
def fixture_log(tmp_path):
    ((parquet, map_path),) = scenario_files(write_av2(tmp_path / "av2"))
    return read_scenario(parquet, map_path)


def test_types_sizes_and_observed_steps(fixture_log):
    objects = fixture_log.objects
    by_id = {oid: i for i, oid in enumerate(objects.ids)}
    assert objects.types[by_id["bus"]] is AgentType.VEHICLE and objects.length_m[by_id["bus"]] == 12.0
    assert (objects.length_m[by_id["car"]], objects.width_m[by_id["car"]]) == (4.5, 1.9)  # no size in the source
    assert objects.types[by_id["bike"]] is AgentType.BICYCLE and objects.types[by_id["walker"]] is AgentType.PEDESTRIAN
    assert not objects.valid[by_id["walker"], :30].any() and objects.valid[by_id["walker"], 30:].all()
    assert "AV" not in by_id and fixture_log.ego_valid.all()
    assert objects.speed[by_id["car"], 0] == pytest.approx(10.0)
    assert fixture_log.ego_footprint == ARGO_FUSION and ARGO_FUSION.width_m == 1.852  # Ford's figure, not the data's


def test_the_map(fixture_log):
    lanes = {lane.id: lane for lane in fixture_log.lanes}
    assert set(lanes) == {"1", "2", "3"}  # the bike lane is not a vehicle lane
    assert lanes["2"].is_connector and not lanes["1"].is_connector and lanes["1"].successors == ("2",)
    kinds = sorted(p.kind.value for p in fixture_log.polygons)
    assert kinds == ["crosswalk", "drivable_area", "intersection"]
    drivable = next(p for p in fixture_log.polygons if p.kind is PolygonKind.DRIVABLE_AREA)
    assert len(drivable.ring) == 4  # AV2's closing vertex dropped
    assert any("no traffic lights" in note for note in fixture_log.notes)


def test_frames_and_what_the_human_scores(fixture_log):
    scenes = one_stage_scenes(fixture_log, "fixture", stride_s=1.0)
    singles = [s for s in scenes if s.identity.role.value == "single"]
    assert [s.extras["step"] for s in singles] == [20, 30, 40, 50, 60]  # 1.5 s + 0.5 s before, 4 s after, in 110 steps
    first = singles[0]
    assert first.ego.history_velocity[-1, 0] == pytest.approx(10.0)
    speed = np.maximum(10.0 - np.maximum(np.arange(110) * 0.1 - 5.0, 0.0), 0.0)  # the fixture's AV
    assert first.ego.future_poses[-1, 0] == pytest.approx(0.1 * speed[20:60].sum())  # 4 s ahead, in the ego frame
    assert first.traffic_lights == () and first.ego.driving_command.value == "straight"
    assert set(first.map.route_lane_ids) == {"1", "2"}
    for scene in singles:
        result, _ = score_plan(scene, scene.ego.future_poses, ScoringOptions(traffic="log", human_filter=False))
        assert all(result.values[m] == 1.0 for m in ("nc", "dac", "ddc", "tlc")), (scene.extras["step"], result.values)


def test_a_plan_off_the_drivable_area_fails_dac(fixture_log):
    """Not a vacuous map: the drivable area ends 5.25 m to the left."""
    scene = next(s for s in one_stage_scenes(fixture_log, "fixture") if s.identity.role.value == "single")
    t = 0.5 * np.arange(1, 9)
    swerve = np.column_stack([10.0 * t, 2.0 * t, np.zeros(8)])
    result, _ = score_plan(scene, swerve, ScoringOptions(traffic="log", human_filter=False))
    assert result.values["dac"] == 0.0


@pytest.mark.skipif(not SHARED.is_dir(), reason="the shared real sample is not beside the project")
def test_the_shared_argoverse_scenario():
    ((parquet, map_path),) = scenario_files(SHARED / "av2-forecasting")
    log = read_scenario(parquet, map_path)
    assert (log.num_samples, log.objects.num_objects, len(log.lanes)) == (110, 57, 34)
    scenes = one_stage_scenes(log, "shared", stride_s=1.0)
    assert len(scenes) == 10
    for scene in scenes[::2]:
        result, _ = score_plan(scene, scene.ego.future_poses, ScoringOptions(traffic="log", human_filter=False))
        assert all(result.values[m] == 1.0 for m in ("nc", "dac", "ddc", "tlc")), result.values


def test_damaged_files_name_the_file(tmp_path):
    folder = write_av2(tmp_path / "av2")
    ((parquet, map_path),) = scenario_files(folder)
    parquet.write_bytes(parquet.read_bytes()[:200])
    with pytest.raises(SourceError, match=f"{parquet}: not an Argoverse 2 scenario table"):
        read_scenario(parquet, map_path)
    map_path.write_text('{"lane_segments": {}}')
    with pytest.raises(SourceError, match=f"{map_path}: not an Argoverse 2 map archive"):
        read_scenario(scenario_files(write_av2(tmp_path / "ok"))[0][0], map_path)
    map_path.unlink()
    with pytest.raises(SourceError, match="expected one log_map_archive"):
        scenario_files(folder)
