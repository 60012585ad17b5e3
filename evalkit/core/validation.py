"""What makes a scene scoreable, checked once for every scene whether it was built in memory
(:func:`evalkit.metrics.api.build_scene`) or read from disk (:func:`evalkit.scenarios.schema.load_scene`).

A scene that breaks a rule is refused with a :class:`SceneError` naming the field, what was found and what was
expected, instead of scoring silently wrong (a closed or degenerate ring gives DAC 0 to every plan, a map with no
drivable polygon too, a zero speed limit a division by zero in EP's reference, world-frame expert poses NC 0).
The file format's own typing (JSON types, array dtypes, ranges) is the schema's; this is what every scene must
satisfy whatever it came from.
"""

from __future__ import annotations

import numpy as np

from evalkit.core.scene import (
    AGENT_NUM_SAMPLES,
    DRIVABLE_KINDS,
    EGO_HISTORY_NUM_SAMPLES,
    MapPolygon,
    PolygonKind,
    Scene,
    SceneMap,
)
from evalkit.core.types import AgentType, DrivingCommand, TrafficLightState

MIN_RING_AREA_M2 = 1e-6
FIRST_EXPERT_POSE_MAX_M = 40.0
"""The expert's pose 0.5 s ahead lies at most this far from the ego in its own frame (80 m/s); farther, the poses
are in another frame (the world's, most likely)."""


class SceneError(ValueError):
    """A scene that breaks a rule of :func:`check_scene`: ``field`` (a dotted path into the scene), what was found and
    what was expected."""

    def __init__(self, field: str, found, expected: str):
        self.field, self.found, self.expected = field, found, expected
        super().__init__(f"{field}: expected {expected}, got {found}")


def _ring_problem(ring: np.ndarray) -> str | None:
    """Why ``ring`` (P, 2) is not a usable simple-polygon outline, or None."""
    ring = np.asarray(ring)
    if ring.ndim != 2 or ring.shape[1] != 2 or len(ring) < 3:
        return f"shape {ring.shape}"
    if not np.all(np.isfinite(ring)):
        return "a non-finite vertex"
    if np.array_equal(ring[0], ring[-1]):
        return "its first vertex repeated at the end (a closed ring)"
    repeats = np.flatnonzero(np.all(ring[1:] == ring[:-1], axis=1))
    if len(repeats):
        return f"vertex {int(repeats[0]) + 1} repeating the one before it"
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
    if area < MIN_RING_AREA_M2:
        return f"an area of {area:.3g} m^2"
    return None


def _check_polygon(pg: MapPolygon, where: str) -> None:
    if not isinstance(pg.id, str) or not pg.id:
        raise SceneError(f"{where}.id", repr(pg.id), "a non-empty string")
    if not isinstance(pg.kind, PolygonKind):
        raise SceneError(f"{where}.kind", repr(pg.kind), f"a PolygonKind ({', '.join(k.value for k in PolygonKind)})")
    problem = _ring_problem(pg.ring)
    if problem:
        raise SceneError(f"{where}.ring", problem, "an open ring (P >= 3, 2) of distinct vertices enclosing an area")


def check_map(scene_map: SceneMap) -> None:
    """The map's rules: lanes with ids, finite centrelines, positive widths and speed limits, known references;
    polygons with usable rings; at least one drivable polygon; the route on known lanes."""
    ids = []
    for i, lane in enumerate(scene_map.lanes):
        w = f"map.lanes[{i}]"
        if not isinstance(lane.id, str) or not lane.id:
            raise SceneError(f"{w}.id", repr(lane.id), "a non-empty string")
        ids.append(lane.id)
        line = np.asarray(lane.centerline)
        if line.ndim != 2 or line.shape[1] != 2 or len(line) < 2 or not np.all(np.isfinite(line)):
            raise SceneError(f"{w}.centerline", f"shape {line.shape}", "a finite (P >= 2, 2) polyline [m, world]")
        for name, unit in (("width_m", "m"), ("speed_limit_mps", "m/s")):
            value = getattr(lane, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value) or value <= 0:
                raise SceneError(f"{w}.{name}", repr(value), f"a finite number > 0 [{unit}]")
        if not isinstance(lane.roadblock_id, str) or not lane.roadblock_id:
            raise SceneError(f"{w}.roadblock_id", repr(lane.roadblock_id), "a non-empty string")
        if lane.polygon is not None:
            problem = _ring_problem(lane.polygon)
            if problem:
                raise SceneError(f"{w}.polygon", problem, "an open ring of distinct vertices enclosing an area")
    if len(set(ids)) != len(ids):
        raise SceneError("map.lanes[*].id", next(i for i in ids if ids.count(i) > 1), "unique lane ids")
    known = set(ids)
    for i, lane in enumerate(scene_map.lanes):
        for key in ("successors", "predecessors"):
            for ref in getattr(lane, key):
                if ref not in known:
                    raise SceneError(f"map.lanes[{i}].{key}", repr(ref), "ids of lanes in map.lanes")
        for key in ("left_neighbor", "right_neighbor"):
            ref = getattr(lane, key)
            if ref is not None and ref not in known:
                raise SceneError(f"map.lanes[{i}].{key}", repr(ref), "the id of a lane in map.lanes, or None")
    for i, pg in enumerate(scene_map.polygons):
        _check_polygon(pg, f"map.polygons[{i}]")
    if not any(pg.kind in DRIVABLE_KINDS for pg in scene_map.polygons):
        kinds = ", ".join(k.value for k in DRIVABLE_KINDS)
        raise SceneError("map.polygons", "no drivable polygon (DAC would be 0 for every plan)", f"one of kind {kinds}")
    for ref in scene_map.route_lane_ids:
        if ref not in known:
            raise SceneError("map.route_lane_ids", repr(ref), "ids of lanes in map.lanes")


def _check_agents(scene: Scene) -> None:
    ag = scene.agents
    n = len(ag.ids)
    if not all(isinstance(i, str) and i for i in ag.ids) or len(set(ag.ids)) != n:
        raise SceneError("agents.ids", list(ag.ids)[:5], "unique non-empty strings")
    for i, t in enumerate(ag.types):
        if not isinstance(t, AgentType):
            raise SceneError(f"agents.types[{i}]", repr(t), "an AgentType (see evalkit.core.types.agent_type)")
    for name in ("length_m", "width_m"):
        arr = np.asarray(getattr(ag, name))
        if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
            raise SceneError(f"agents.{name}", f"shape {arr.shape}, min {arr.min() if arr.size else None}", "(N,) > 0")
    valid = np.asarray(ag.valid)
    if valid.shape != (n, AGENT_NUM_SAMPLES) or valid.dtype != bool:
        raise SceneError("agents.valid", f"shape {valid.shape} {valid.dtype}", f"bool ({n}, {AGENT_NUM_SAMPLES})")
    for name in ("x", "y", "heading", "speed"):
        arr = np.asarray(getattr(ag, name))
        if arr.shape != valid.shape:
            raise SceneError(f"agents.{name}", f"shape {arr.shape}", f"({n}, {AGENT_NUM_SAMPLES})")
        bad = ~np.isfinite(arr)
        if bad.any():
            i, k = (int(v) for v in np.argwhere(bad)[0])
            observed = "an observed" if valid[i, k] else "an unobserved"
            raise SceneError(f"agents.{name}[{i}, {k}]", f"{arr[i, k]} at {observed} sample", "a finite number")


def _check_ego(scene: Scene) -> None:
    ego = scene.ego
    samples = len(np.asarray(ego.history_pose))
    for name, cols in (("history_pose", 3), ("history_velocity", 2), ("history_acceleration", 2)):
        arr = np.asarray(getattr(ego, name))
        if arr.ndim != 2 or arr.shape[1] != cols or not 1 <= len(arr) <= EGO_HISTORY_NUM_SAMPLES or len(arr) != samples:
            raise SceneError(
                f"ego.{name}",
                f"shape {arr.shape}",
                f"(P, {cols}) with 1 <= P <= {EGO_HISTORY_NUM_SAMPLES} samples at 10 Hz ending at t = 0, P the same "
                "for pose, velocity and acceleration",
            )
        if not np.all(np.isfinite(arr)):
            raise SceneError(f"ego.{name}", "a non-finite value", "finite values")
    if ego.future_poses is not None:
        future = np.asarray(ego.future_poses)
        if future.shape != (8, 3) or not np.all(np.isfinite(future)):
            raise SceneError("ego.future_poses", f"shape {future.shape}", "finite (8, 3) poses in the ego frame")
        first = float(np.hypot(*future[0, :2]))
        if first > FIRST_EXPERT_POSE_MAX_M:
            to_world = float(np.hypot(*(future[0, :2] - ego.current_pose[:2])))
            hint = " (it lies near the ego's world pose: world-frame poses?)" if to_world < first else ""
            raise SceneError(
                "ego.future_poses",
                f"the 0.5 s pose {first:.1f} m from the ego{hint}",
                f"poses in the ego rear-axle frame (x forward, y left), the first within {FIRST_EXPERT_POSE_MAX_M:g} m",
            )
    box = ego.footprint
    for name in ("length_m", "width_m"):
        value = getattr(box, name)
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not np.isfinite(value) or value <= 0:
            raise SceneError(f"ego.footprint.{name}", repr(value), "a finite number > 0 [m]")
    offset = box.rear_axle_to_center_m
    if not isinstance(offset, (int, float)) or not np.isfinite(offset) or abs(offset) > box.length_m / 2:
        raise SceneError(
            "ego.footprint.rear_axle_to_center_m", repr(offset), "a finite offset [m] within half the box's length"
        )
    if not isinstance(ego.driving_command, DrivingCommand):
        allowed = ", ".join(c.value for c in DrivingCommand)
        raise SceneError("ego.driving_command", repr(ego.driving_command), f"a DrivingCommand ({allowed})")


def check_scene(scene: Scene) -> Scene:
    """``scene`` if it satisfies every rule (see the module), else :class:`SceneError` for the first it breaks."""
    check_map(scene.map)
    lanes = {lane.id: lane for lane in scene.map.lanes}
    codes = {int(s) for s in TrafficLightState}
    for i, light in enumerate(scene.traffic_lights):
        for ref in light.lane_ids:
            if ref not in lanes or not lanes[ref].is_connector:
                raise SceneError(f"traffic_lights[{i}].lane_ids", repr(ref), "ids of lane connectors in map.lanes")
        states = np.asarray(light.states)
        if not set(np.unique(states).tolist()) <= codes:
            raise SceneError(f"traffic_lights[{i}].states", np.unique(states).tolist(), f"codes in {sorted(codes)}")
    _check_agents(scene)
    _check_ego(scene)
    return scene
