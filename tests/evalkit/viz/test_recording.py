import numpy as np
import pytest

pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from evalkit.core.sensors.camera import render_scene_frame  # noqa: E402
from evalkit.results.records import Evidence, SceneRecord  # noqa: E402
from evalkit.results.rundir import RunDir  # noqa: E402
from evalkit.run.runner import RunConfig, run  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402
from evalkit.viz.recording import record_scene, wants_recording  # noqa: E402


def _read(path):
    chunks = RrdReader(str(path)).store().stream().to_chunks()
    entities = {c.entity_path for c in chunks}
    steps = {}
    for c in chunks:
        if not c.is_static and "step" in c.timeline_names:
            steps.setdefault(c.entity_path, set()).update(c.to_record_batch().column("step").to_pylist())
    texts = [
        t for c in chunks if c.entity_path == "/events" for t in c.to_record_batch().column("TextLog:text").to_pylist()
    ]
    return entities, steps, texts


def _record(scene, plan=None, valid=True, reason="", **values):
    evidence = {k[:-5]: v for k, v in values.items() if k.endswith("_evid")}
    values = {k: v for k, v in values.items() if not k.endswith("_evid")}
    return SceneRecord(
        token=scene.token,
        group=scene.token,
        role="single",
        stage=1,
        family="f",
        difficulty="easy",
        log_id="l",
        start_point=(0.0, 0.0),
        valid=valid,
        reason=reason,
        values=values,
        evidence=evidence,
        plan=None if plan is None else tuple(map(tuple, np.asarray(plan, float))),
    )


@pytest.fixture(scope="module")
def scene(generated_dir, generated_rows):
    row = next(r for r in generated_rows if r["role"] == "single" and r["family"] == "signalized_intersection")
    return load_scene(generated_dir / f"{row['token']}.json")


def test_a_recording_holds_the_map_the_traffic_the_plans_and_the_first_infraction(scene, tmp_path):
    plan = np.column_stack([np.arange(1, 9) * 6.0, np.zeros(8), np.zeros(8)])
    record = _record(scene, plan, nc=0.0, dac=1.0, ep=0.7, nc_evid=Evidence(12, "veh3", "active_front"))
    path = record_scene(tmp_path / "s.rrd", scene, record, cameras=(render_scene_frame(scene),))
    entities, steps, texts = _read(path)
    for entity in (
        "/world/map/lanes",
        "/world/map/connectors",
        "/world/lights",
        "/world/agents",
        "/world/ego",
        "/world/plan",
        "/world/rollout",
        "/world/pdm_closed",
        "/world/human",
        "/world/points",
        "/cameras/cam0/rgb",
        "/metrics/nc",
        "/events",
    ):
        assert entity in entities, entity
    assert steps["/world/ego"] == set(range(41)) and steps["/world/lights"] == set(range(41))
    assert any("nc first fails at step 12 (veh3): active_front" in t for t in texts)
    assert not list(tmp_path.glob("*.partial"))


def test_an_invalid_plan_is_recorded_with_its_reason(scene, tmp_path):
    path = record_scene(tmp_path / "bad.rrd", scene, _record(scene, valid=False, reason="trajectory: NaN at pose 3"))
    entities, _, texts = _read(path)
    assert "/world/human" in entities and "/world/ego" not in entities
    assert any("invalid plan: trajectory: NaN at pose 3" in t for t in texts)


def test_failures_mode_records_only_failing_scenes(tiny_navhard, scene, tmp_path):
    assert wants_recording("failures", _record(scene, nc=1.0, dac=0.0)) and not wants_recording(
        "failures", _record(scene, nc=1.0)
    )
    assert wants_recording("failures", _record(scene, valid=False, reason="x"))
    out = tmp_path / "run"
    run(RunConfig(agent="constant-velocity", split="navhard-mini", stages=2, limit=2, record="failures"), out)
    rows = [r for g in RunDir(out).groups() for r in g.records]
    failing = {r.token for r in rows if wants_recording("failures", r)}
    assert {p.stem for p in (out / "recordings").glob("*.rrd")} == failing
    snapped = {r.token for r in rows if r.first_failure() is not None}
    assert snapped and {p.stem for p in (out / "snapshots").glob("*.png")} == snapped


def test_a_snapshot_names_the_first_failing_multiplier(scene, tmp_path):
    from evalkit.viz.snapshots import snapshot

    plan = np.column_stack([np.arange(1, 9) * 6.0, np.zeros(8), np.zeros(8)])
    record = _record(scene, plan, nc=0.0, nc_evid=Evidence(20), dac=0.0, dac_evid=Evidence(9), tlc=1.0)
    assert record.first_failure() == ("dac", 9)
    passing = _record(scene, plan, nc=1.0, dac=1.0)
    assert passing.first_failure() is None and snapshot(tmp_path / "none.png", scene, passing) is None
    png = snapshot(tmp_path / "s.png", scene, record)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_a_snapshot_is_cropped_to_the_paths_and_the_responsible_object():
    from evalkit.viz.snapshots import MIN_HALF_VIEW_M, view_bounds

    rollout = np.column_stack([np.linspace(100.0, 140.0, 41), np.full(41, -20.0)])
    (x0, y0), (x1, y1) = view_bounds([rollout, np.array([[150.0, -20.0]])], margin_m=5.0)
    assert (x0, x1) == pytest.approx((95.0, 155.0)) and y1 - y0 == pytest.approx(60.0)  # square, around the action
    (x0, y0), (x1, y1) = view_bounds([np.array([[0.0, 0.0]])], margin_m=1.0)
    assert x1 - x0 == pytest.approx(2 * MIN_HALF_VIEW_M)  # a standing ego still gets a readable window


def test_view_makes_a_missing_recording_from_the_run(tiny_navhard, tmp_path, capsys):
    from evalkit.cli import main

    out = tmp_path / "run"
    run(RunConfig(agent="constant-velocity", split="navhard-mini", stages=1, limit=1), out)
    token = RunDir(out).groups()[0].records[0].token
    assert main(["view", str(out), token, "--no-viewer"]) == 0
    assert (out / "recordings" / f"{token}.rrd").is_file() and "rerun " in capsys.readouterr().out
    assert main(["view", str(out), "nope", "--no-viewer"]) == 2


def test_followups_and_a_geometry_forecast_are_recorded(scene, tmp_path):
    plan = np.column_stack([np.arange(1, 9) * 5.0, np.zeros(8), np.zeros(8)])
    predicted = np.zeros((8, 4, 32, 64, 3))
    predicted[..., 0] = 10.0  # a wall 10 m ahead at every step
    path = record_scene(
        tmp_path / "f.rrd",
        scene,
        _record(scene, plan),
        followups=[(np.array([1.0, 2.0]), 0.75), (np.array([3.0, 4.0]), 0.25)],
        forecast={"points": predicted},
    )
    entities, steps, _ = _read(path)
    assert "/world/followups" in entities
    assert steps["/world/forecast/predicted"] == steps["/world/forecast/true"] == {5, 10, 15, 20, 25, 30, 35, 40}


def test_geowam_forecasts_metric_point_maps_for_the_recording(generated_dir, generated_rows):
    pytest.importorskip("torch")
    from evalkit.agents.base import agent_input_from_scene
    from evalkit.agents.geowam.agent import GeoWAMAgent

    row = next(r for r in generated_rows if r["role"] == "single")
    scene_ = load_scene(generated_dir / f"{row['token']}.json")
    frames = tuple(render_scene_frame(scene_, step=s) for s in (-10, -5, 0))
    forecast = GeoWAMAgent().forecast(agent_input_from_scene(scene_, cameras=frames))
    depth = np.linalg.norm(forecast["points"], axis=-1)
    assert forecast["points"].shape == (8, 4, 32, 64, 3) and 1.0 < np.median(depth) < 60.0  # metres, not x0.1 units
