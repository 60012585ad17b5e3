"""rerun recordings of scored scenes: one ``.rrd`` per scene, on a 10 Hz time line (``step`` 0..40, ``sim_time``).

World frame, z up, metres. What a recording holds:

* ``world/map/*`` (static): lane centrelines, connectors, and the polygons by kind (roadblocks, intersections,
  car parks, crosswalks);
* ``world/lights``: a point on each governed connector's start, coloured by its state at that step;
* ``world/agents``: every object's box, labelled with its id and type, as the traffic policy moved it;
* ``world/ego``: the ego's box along the simulated rollout;
* ``world/plan`` (the 8 planned poses), ``world/rollout`` (the tracked 41 states), ``world/pdm_closed`` (the scorer's
  reference), ``world/human`` (the logged expert, simulated the same way), all static;
* ``cameras/camN/rgb`` and ``world/points`` (every valid pixel's 3-D point) at step 0 when the agent saw cameras;
* ``world/followups`` (stage-1 scenes of a two-stage group): the stage-2 start points, sized by kernel weight;
* ``world/forecast/predicted`` and ``world/forecast/true`` at each 0.5 s step for agents that forecast geometry
  (GeoWAM): its predicted future point maps beside the true ones;
* ``metrics/NAME`` scalars and ``events`` text: each sub-metric's value, and its first infraction at the step it
  happens.

The scene is re-simulated here from its plan (deterministic, so it equals what was scored), which keeps the
scoring path free of recording code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evalkit.core import constants as C
from evalkit.core.frames import relative_to_absolute_poses
from evalkit.core.scene import PolygonKind, Scene
from evalkit.core.traffic import TrafficInput, simulate_traffic
from evalkit.core.types import AgentType, TrafficLightState, Trajectory
from evalkit.core.types import StateIndex as S
from evalkit.metrics.api import human_rollout, scene_initial_state
from evalkit.metrics.context import map_layers, observation_from_traffic
from evalkit.metrics.pdm_closed import pdm_closed
from evalkit.results.records import SceneRecord

APPLICATION_ID = "evalkit"
LIGHT_COLOURS = {
    TrafficLightState.GREEN: (40, 200, 60),
    TrafficLightState.YELLOW: (240, 200, 30),
    TrafficLightState.RED: (230, 40, 40),
    TrafficLightState.UNKNOWN: (150, 150, 150),
}
POLYGON_COLOURS = {
    PolygonKind.ROADBLOCK: (120, 120, 130),
    PolygonKind.INTERSECTION: (170, 140, 90),
    PolygonKind.CARPARK: (90, 130, 170),
    PolygonKind.CROSSWALK: (230, 230, 230),
    PolygonKind.DRIVABLE_AREA: (120, 120, 130),
}
AGENT_CLASS_IDS = {t: i + 1 for i, t in enumerate(AgentType)}
BOX_HEIGHT_M = 1.6


def _xyz(xy: np.ndarray, z: float = 0.05) -> np.ndarray:
    xy = np.asarray(xy, dtype=np.float64)
    return np.column_stack([xy[:, 0], xy[:, 1], np.full(len(xy), z)])


def _boxes(x, y, heading, length, width):
    import rerun as rr

    centers = np.column_stack([x, y, np.full(len(x), BOX_HEIGHT_M / 2)])
    half = np.column_stack([np.asarray(length) / 2, np.asarray(width) / 2, np.full(len(x), BOX_HEIGHT_M / 2)])
    rotations = [rr.RotationAxisAngle(axis=[0, 0, 1], radians=float(h)) for h in heading]
    return centers, half, rotations


def _ego_centres(states: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    h = states[:, S.HEADING]
    off = C.EGO_REAR_AXLE_TO_CENTER_M
    return states[:, S.X] + off * np.cos(h), states[:, S.Y] + off * np.sin(h)


def _log_map(rec, scene: Scene) -> None:
    import rerun as rr

    lanes = [_xyz(lane.centerline) for lane in scene.map.lanes if not lane.is_connector]
    connectors = [_xyz(lane.centerline) for lane in scene.map.lanes if lane.is_connector]
    if lanes:
        rec.log("world/map/lanes", rr.LineStrips3D(lanes, colors=[[255, 255, 255]], radii=0.08), static=True)
    if connectors:
        rec.log("world/map/connectors", rr.LineStrips3D(connectors, colors=[[200, 200, 120]], radii=0.05), static=True)
    for kind, colour in POLYGON_COLOURS.items():
        rings = [_xyz(np.vstack([p.ring, p.ring[:1]]), 0.02) for p in scene.map.polygons if p.kind == kind]
        if rings:
            rec.log(f"world/map/{kind.value}", rr.LineStrips3D(rings, colors=[colour], radii=0.06), static=True)


def _light_points(scene: Scene) -> tuple[list, np.ndarray]:
    lanes = {lane.id: lane for lane in scene.map.lanes}
    owners, points = [], []
    for i, light in enumerate(scene.traffic_lights):
        for lane_id in light.lane_ids:
            if lane_id in lanes:
                owners.append(i)
                points.append(lanes[lane_id].centerline[0])
    return owners, np.array(points).reshape(-1, 2)


def replay(scene: Scene, plan: Trajectory | np.ndarray, traffic: str = "reactive"):
    """The scored rollout again (deterministic): ego states (41, 11), the traffic frames, and the planned poses in
    the world frame (8, 3)."""
    from evalkit.core.tracker import simulate_plan

    trajectory = plan if isinstance(plan, Trajectory) else Trajectory(np.asarray(plan, dtype=np.float64))
    states = simulate_plan(scene_initial_state(scene), trajectory)
    frames = simulate_traffic(TrafficInput.from_scene(scene), states, traffic)
    return states, frames, relative_to_absolute_poses(scene.ego.current_pose, trajectory.poses)


def record_scene(
    path: Path | str,
    scene: Scene,
    record: SceneRecord,
    traffic: str = "reactive",
    cameras: tuple = (),
    followups: list[tuple[np.ndarray, float]] = (),
    forecast: dict | None = None,
) -> Path:
    """Write the recording of one scored scene to ``path`` (.rrd) and return it. ``record`` holds the plan (None
    for an invalid plan: the map, the log and the reason are still recorded), the sub-metrics and their evidence.
    ``followups``: for a stage-1 scene, its stage-2 start points (world x, y [m]) and
    kernel weights. ``forecast``: an agent's predicted future point maps, ``{"points": (F, V, H, W, 3)}`` in the ego
    frame of each future 0.5 s step, logged beside the true ones rendered from the simulated rollout."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=scene.token)
    partial = path.with_name(path.name + ".partial")
    rec.save(str(partial))  # renamed once complete: a killed run never leaves a truncated .rrd behind
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_map(rec, scene)
        state0 = scene_initial_state(scene)
        states, frames = None, None
        if record.plan is not None:
            states, frames, planned = replay(scene, record.plan, traffic)
            rec.log(
                "world/plan",
                rr.LineStrips3D(
                    [_xyz(np.vstack([state0[None, :2], planned[:, :2]]), 0.3)],
                    colors=[[0, 200, 255]],
                    radii=0.12,
                    labels=["plan"],
                ),
                static=True,
            )
            rec.log(
                "world/plan/poses",
                rr.Points3D(_xyz(planned[:, :2], 0.3), colors=[[0, 200, 255]], radii=0.3),
                static=True,
            )
            rec.log(
                "world/rollout",
                rr.LineStrips3D([_xyz(states[:, :2], 0.25)], colors=[[255, 140, 0]], radii=0.1, labels=["rollout"]),
                static=True,
            )
            obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
            reference = pdm_closed(state0, map_layers(scene.map, scene.ego.current_pose), obs).states
            rec.log(
                "world/pdm_closed",
                rr.LineStrips3D(
                    [_xyz(reference[:, :2], 0.2)], colors=[[180, 80, 255]], radii=0.08, labels=["pdm-closed"]
                ),
                static=True,
            )
        if len(followups):
            xy = np.array([p for p, _ in followups], dtype=np.float64).reshape(-1, 2)
            w = np.array([wt for _, wt in followups], dtype=np.float64)
            rec.log(
                "world/followups",
                rr.Points3D(
                    _xyz(xy, 0.4), radii=0.3 + 1.2 * w, colors=[[255, 60, 200]], labels=[f"w {v:.2f}" for v in w]
                ),
                static=True,
            )
        if forecast is not None and states is not None:
            _log_forecast(rec, scene, states, forecast)
        human, _ = human_rollout(scene, traffic)
        rec.log(
            "world/human",
            rr.LineStrips3D([_xyz(human[:, :2], 0.15)], colors=[[60, 220, 60]], radii=0.08, labels=["human"]),
            static=True,
        )
        for name in record.definition.names:
            rec.log(f"metrics/{name}", rr.SeriesLines(names=[name]), static=True)
        owners, light_xy = _light_points(scene)
        for step in range(C.NUM_SIM_STATES):
            rec.set_time("step", sequence=step)
            rec.set_time("sim_time", duration=step * C.SIM_DT_S)
            if len(light_xy):
                colours = [LIGHT_COLOURS[scene.traffic_lights[i].state_at_step(step)] for i in owners]
                rec.log("world/lights", rr.Points3D(_xyz(light_xy, 3.0), colors=colours, radii=0.6))
            if frames is not None:
                alive = frames.valid[:, step]
                if alive.any():
                    centers, half, rotations = _boxes(
                        frames.x[alive, step],
                        frames.y[alive, step],
                        frames.heading[alive, step],
                        frames.length_m[alive],
                        frames.width_m[alive],
                    )
                    ids = [i for i, a in zip(frames.ids, alive) if a]
                    types = [t for t, a in zip(frames.types, alive) if a]
                    rec.log(
                        "world/agents",
                        rr.Boxes3D(
                            centers=centers,
                            half_sizes=half,
                            rotation_axis_angles=rotations,
                            labels=[f"{i} {t.value}" for i, t in zip(ids, types)],
                            class_ids=[AGENT_CLASS_IDS[t] for t in types],
                        ),
                    )
                else:
                    rec.log("world/agents", rr.Clear(recursive=False))
            if states is not None:
                _log_ego(rec, states[step])
            if step == 0:
                _log_cameras(rec, cameras, scene.ego.current_pose)
            _log_record(rec, record, step, "plan", f"step {step}")
    finally:
        rec.disconnect()
    partial.replace(path)
    return path


def _log_ego(rec, state: np.ndarray) -> None:
    """The ego's box at one rear-axle state (11,)."""
    import rerun as rr

    cx, cy = _ego_centres(state[None])
    centers, half, rotations = _boxes(cx, cy, state[None, S.HEADING], [C.EGO_LENGTH_M], [C.EGO_WIDTH_M])
    rec.log(
        "world/ego",
        rr.Boxes3D(
            centers=centers, half_sizes=half, rotation_axis_angles=rotations, colors=[[0, 200, 255]], labels=["ego"]
        ),
    )


def _log_record(rec, record: SceneRecord, step: int, what: str, when: str) -> None:
    """At step 0 the record's sub-metrics (and why it is invalid); at every step the first infractions that happen
    there (``when`` says where that is on the time line)."""
    import rerun as rr

    if step == 0:
        for name in record.definition.names:
            if np.isfinite(record.value(name)):
                rec.log(f"metrics/{name}", rr.Scalars(record.value(name)))
        if not record.valid:
            rec.log("events", rr.TextLog(f"invalid {what}: {record.reason}", level="ERROR"))
    for name, ev in record.evidence.items():
        if ev.step == step:
            level = "ERROR" if name in record.definition.multipliers else "WARN"
            rec.log(
                "events",
                rr.TextLog(
                    f"{name} first fails at {when}"
                    + (f" ({ev.object_id})" if ev.object_id else "")
                    + (f": {ev.detail}" if ev.detail else ""),
                    level=level,
                ),
            )


def _to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    x, y, h = pose
    return np.column_stack(
        [
            x + np.cos(h) * points[:, 0] - np.sin(h) * points[:, 1],
            y + np.sin(h) * points[:, 0] + np.cos(h) * points[:, 1],
            points[:, 2],
        ]
    )


def _log_forecast(rec, scene: Scene, states: np.ndarray, forecast: dict) -> None:
    """Predicted future points (each step in its own future ego frame) and the true ones (the objects where the log
    has them), both placed at the simulated ego pose of that step, on the step time line."""
    import rerun as rr

    from evalkit.core.sensors.camera import render_scene_frame

    predicted = np.asarray(forecast["points"])
    views = predicted.shape[1]
    every = int(round(C.TRAJECTORY_INTERVAL_S / C.SIM_DT_S))
    for k in range(len(predicted)):
        step = every * (k + 1)
        pose = states[step, [S.X, S.Y, S.HEADING]]
        true = render_scene_frame(scene, step=step, ego_pose=pose)
        rec.set_time("step", sequence=step)
        rec.set_time("sim_time", duration=step * C.SIM_DT_S)
        seen = true.valid[:views]
        rec.log(
            "world/forecast/predicted",
            rr.Points3D(_to_world(predicted[k][seen], pose), colors=[[255, 80, 80]], radii=0.08),
        )
        rec.log(
            "world/forecast/true",
            rr.Points3D(_to_world(true.points[:views][seen], pose), colors=[[80, 200, 80]], radii=0.08),
        )


def _log_cameras(rec, cameras: tuple, pose: np.ndarray) -> None:
    """The newest camera frame: each view's RGB, and every valid pixel's 3-D point moved from the ego frame at
    t = 0 (``pose``: world x, y, heading of the rear axle) into the world."""
    import rerun as rr

    if not cameras:
        return
    frame = cameras[-1]
    for v in range(frame.rgb.shape[0]):
        rec.log(f"cameras/cam{v}/rgb", rr.Image(frame.rgb[v]))
    rec.log(
        "world/points",
        rr.Points3D(_to_world(frame.points[frame.valid], pose), colors=frame.rgb[frame.valid], radii=0.08),
    )


def wants_recording(mode: str, record: SceneRecord) -> bool:
    """``mode`` "all" records every scene; "failures" those with an invalid plan or a multiplier below 1."""
    return mode == "all" or not record.valid or bool(record.failing_multipliers())


def record_drive(path: Path | str, drive, group) -> Path:
    """The recording of one closed-loop drive (:class:`evalkit.sim.closed_loop.Drive`) and its result ``group``: the
    world's map, the lights' programme, every object and the ego at every 10 Hz step of the whole drive, each plan
    from the step it was made (``world/plan``), the logged expert's path, the drive's CLS sub-metrics, each window's
    EPDMS at its start and each multiplier's first infraction."""
    import rerun as rr

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=f"{group.id}-closed-loop")
    partial = path.with_name(path.name + ".partial")
    rec.save(str(partial))
    world, record = drive.world, group.scored()
    try:
        rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        _log_map(rec, Scene(drive.scene.identity, world.full_map, (), drive.scene.agents, drive.scene.ego))
        k0, n = world.k0, drive.step
        expert = world.tracks.ego_pose[k0 : k0 + n + 1]
        rec.log(
            "world/human",
            rr.LineStrips3D([_xyz(expert[:, :2], 0.15)], colors=[[60, 220, 60]], radii=0.08, labels=["logged expert"]),
            static=True,
        )
        rec.log(
            "world/rollout",
            rr.LineStrips3D(
                [_xyz(drive.states[: n + 1, :2], 0.25)], colors=[[255, 140, 0]], radii=0.1, labels=["drive"]
            ),
            static=True,
        )
        lanes = {lane.id: lane for lane in world.full_map.lanes}
        light_rows = [
            (j, lanes[lid].centerline[0])
            for j, ids in enumerate(world.tracks.light_lane_ids)
            for lid in ids
            if lid in lanes
        ]
        frames, calls = drive.frames(), {c.step: c for c in drive.calls}
        windows = {
            int(round(w / C.SIM_DT_S)): r
            for w, r in zip((group.drive or {}).get("window_starts_s", []), group.windows())
        }
        for name in record.definition.names:
            rec.log(f"metrics/{name}", rr.SeriesLines(names=[name]), static=True)
        for step in range(n + 1):
            rec.set_time("step", sequence=step)
            rec.set_time("sim_time", duration=step * C.SIM_DT_S)
            if light_rows:
                states = world.tracks.light_states[
                    [j for j, _ in light_rows], min(k0 + step, world.tracks.light_states.shape[1] - 1)
                ]
                rec.log(
                    "world/lights",
                    rr.Points3D(
                        _xyz(np.array([p for _, p in light_rows]), 3.0),
                        colors=[LIGHT_COLOURS[TrafficLightState(int(s))] for s in states],
                        radii=0.6,
                    ),
                )
            alive = frames.valid[:, step]
            if alive.any():
                centers, half, rotations = _boxes(
                    frames.x[alive, step],
                    frames.y[alive, step],
                    frames.heading[alive, step],
                    frames.length_m[alive],
                    frames.width_m[alive],
                )
                types = [t for t, a in zip(frames.types, alive) if a]
                rec.log(
                    "world/agents",
                    rr.Boxes3D(
                        centers=centers,
                        half_sizes=half,
                        rotation_axis_angles=rotations,
                        labels=[f"{i} {t.value}" for i, t in zip([i for i, a in zip(frames.ids, alive) if a], types)],
                        class_ids=[AGENT_CLASS_IDS[t] for t in types],
                    ),
                )
            else:
                rec.log("world/agents", rr.Clear(recursive=False))
            _log_ego(rec, drive.states[step])
            if step in calls:
                pose = drive.states[step, [S.X, S.Y, S.HEADING]]
                planned = relative_to_absolute_poses(pose, calls[step].poses)
                rec.log(
                    "world/plan",
                    rr.LineStrips3D(
                        [_xyz(np.vstack([pose[None, :2], planned[:, :2]]), 0.3)],
                        colors=[[0, 200, 255]],
                        radii=0.12,
                        labels=[f"plan at {step * C.SIM_DT_S:.1f} s"],
                    ),
                )
            if step in windows:
                rec.log("metrics/window_epdms", rr.Scalars(windows[step].epdms))
            _log_record(rec, record, step, "drive", f"{step * C.SIM_DT_S:.1f} s of the drive")
    finally:
        rec.disconnect()
    partial.replace(path)
    return path
