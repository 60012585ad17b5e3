"""CommonRoad scenarios (XML, formats 2018b and 2020a), read with the standard library's XML parser (the format as
``commonroad-io`` documents and writes it; ``tests/scenarios/recorded`` checks this reader against
``commonroad-io``'s own in a venv of its own).

The rules of this source:

* **Time:** the file's ``timeStepSize``; a step other than 0.1 s is resampled to 10 Hz
  (:func:`~evalkit.scenarios.recorded.kinematics.resample`).
* **The ego** is a recorded vehicle: CommonRoad recordings have no ego trajectory. ``ego="auto"`` takes every
  vehicle (car, truck, bus, taxi, priority vehicle) whose trajectory covers at least one scored frame (6 s), one log
  per vehicle; ``ego=ID`` one. Its positions are box centres, moved back to the rear axle
  (:func:`~evalkit.scenarios.recorded.kinematics.centre_to_rear_axle`); its velocity is the logged speed along the
  logged orientation (from the positions where a state has no speed), its acceleration that velocity's derivative.
* **Objects** with their rectangle sizes (a circle's diameter, a polygon's extent), centres and orientations;
  types: car, truck, bus, taxi, priority vehicle, parked vehicle -> vehicle; bicycle, motorcycle -> bicycle;
  pedestrian -> pedestrian; construction zone, road boundary, building, pillar, median strip -> barrier; unknown
  and others -> generic object. A static obstacle stands at its initial state for the whole log.
* **Map:** every lanelet that vehicles drive on (not sidewalks, bicycle lanes or crosswalks) with its bounds as
  its polygon and their mean as its centreline, its successors, predecessors and same-direction adjacent lanelets;
  lanelets of an ``intersection`` (2020a) or of type ``intersection`` are connectors with intersection polygons, the
  others give roadblock polygons (the drivable area); crosswalk lanelets are crosswalks. Speed limits from the
  lanelet's ``speedLimit`` (2018b) or its speed-limit traffic sign (2020a: ``274`` in Germany, ``R2-1`` in the USA,
  in m/s), else 15 m/s.
* **Lights** (2020a ``trafficLight``): the cycle of colours from ``timeOffset`` on, repeated; a light referenced by
  a lanelet governs that lanelet's successors (the connectors past its stop line), as NAVSIM's red-light polygons
  are the connectors. Red and red-yellow are red; inactive is unknown.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from evalkit.core.constants import SIM_DT_S
from evalkit.core.scene import MapPolygon, PolygonKind
from evalkit.core.types import AgentType, TrafficLightState
from evalkit.scenarios.recorded.av2 import SourceError
from evalkit.scenarios.recorded.kinematics import centre_to_rear_axle, resample
from evalkit.scenarios.recorded.log import RecordedLight, RecordedLog, object_tracks
from evalkit.scenarios.recorded.maps import group_roadblocks, intersection_polygons, lane_from_boundaries

FORMATS = ("2018b", "2020a")
VEHICLES = ("car", "truck", "bus", "taxi", "priorityVehicle")
TYPES = {
    **{name: AgentType.VEHICLE for name in (*VEHICLES, "parkedVehicle")},
    "bicycle": AgentType.BICYCLE,
    "motorcycle": AgentType.BICYCLE,
    "pedestrian": AgentType.PEDESTRIAN,
    **{name: AgentType.BARRIER for name in ("constructionZone", "roadBoundary", "building", "pillar", "medianStrip")},
}
NOT_DRIVEN = ("sidewalk", "bicycleLane", "crosswalk")
SPEED_SIGNS = ("274", "R2-1")
"""Speed-limit traffic sign ids: Germany's 274 and the USA's R2-1 (their ``additionalValue`` is in m/s)."""
LIGHT_COLOURS = {
    "red": TrafficLightState.RED,
    "redYellow": TrafficLightState.RED,
    "yellow": TrafficLightState.YELLOW,
    "green": TrafficLightState.GREEN,
    "inactive": TrafficLightState.UNKNOWN,
}
MIN_EGO_STEPS = 61
"""An ego track must cover a scored frame and its predecessor: 2 s before, 4 s after (6 s at 10 Hz)."""


def _float(node, path: str, where: str) -> float:
    found = node.find(path)
    if found is None or found.text is None:
        raise SourceError(f"{where}: no <{path}>")
    try:
        return float(found.text)
    except ValueError:
        raise SourceError(f"{where}: <{path}> is {found.text!r}; expected a number") from None


def _points(bound, where: str) -> np.ndarray:
    pts = [(_float(p, "x", where), _float(p, "y", where)) for p in bound.findall("point")]
    if len(pts) < 2:
        raise SourceError(f"{where}: expected at least 2 points, found {len(pts)}")
    return np.array(pts)


def _speed_limits(root, where: str) -> dict[str, float]:
    signs = {}
    for sign in root.findall("trafficSign"):
        for element in sign.findall("trafficSignElement"):
            if (element.findtext("trafficSignID") or "").strip() in SPEED_SIGNS:
                value = element.findtext("additionalValue")
                if value is not None:
                    signs[sign.get("id")] = float(value)
    limits = {}
    for lanelet in root.findall("lanelet"):
        if lanelet.find("speedLimit") is not None:
            limits[lanelet.get("id")] = _float(lanelet, "speedLimit", f"{where}: lanelet {lanelet.get('id')}")
        for ref in lanelet.findall("trafficSignRef"):
            if ref.get("ref") in signs:
                limits[lanelet.get("id")] = signs[ref.get("ref")]
    return limits


def read_map(root, where: str):
    """(lanes, polygons, light references {light id: governed lane ids}) of a scenario's lanelet network."""
    intersection_ids = {
        ref.get("ref")
        for inter in root.findall("intersection")
        for inc in inter.findall("incoming")
        for tag in ("successorsRight", "successorsStraight", "successorsLeft")
        for ref in inc.findall(tag)
    }
    limits = _speed_limits(root, where)
    driven, crossings, lanes = {}, [], []
    for lanelet in root.findall("lanelet"):
        lid = lanelet.get("id")
        types = {t.text for t in lanelet.findall("laneletType")}
        here = f"{where}: lanelet {lid}"
        if lanelet.find("leftBound") is None or lanelet.find("rightBound") is None:
            raise SourceError(f"{here}: a lanelet needs <leftBound> and <rightBound>")
        left, right = _points(lanelet.find("leftBound"), here), _points(lanelet.find("rightBound"), here)
        if "crosswalk" in types:
            crossings.append(MapPolygon(f"crosswalk:{lid}", PolygonKind.CROSSWALK, np.vstack([left, right[::-1]])))
        elif not types & set(NOT_DRIVEN):
            driven[lid] = (lanelet, left, right, types)

    def refs(lanelet, tag):
        return [r.get("ref") for r in lanelet.findall(tag) if r.get("ref") in driven]

    def side(lanelet, tag):  # an adjacent lanelet of the same direction: a neighbour in the roadblock
        same = (r.get("ref") for r in lanelet.findall(tag) if r.get("drivingDir") == "same" and r.get("ref") in driven)
        return next(same, None)

    for lid, (lanelet, left, right, types) in driven.items():
        centre = (left + right) / 2.0 if len(left) == len(right) else None
        try:
            lanes.append(
                lane_from_boundaries(
                    lid,
                    left,
                    right,
                    centerline=centre,
                    speed_limit_mps=limits.get(lid),
                    is_connector=lid in intersection_ids or "intersection" in types,
                    successors=refs(lanelet, "successor"),
                    predecessors=refs(lanelet, "predecessor"),
                    left_neighbor=side(lanelet, "adjacentLeft"),
                    right_neighbor=side(lanelet, "adjacentRight"),
                )
            )
        except ValueError as exc:
            raise SourceError(f"{where}: {exc}") from None
    lanes = group_roadblocks(lanes)
    polygons = intersection_polygons(lanes) + crossings
    polygons += [
        MapPolygon(f"roadblock:{lane.id}", PolygonKind.ROADBLOCK, lane.polygon)
        for lane in lanes
        if not lane.is_connector
    ]
    lights = {}
    by_id = {lane.id: lane for lane in lanes}
    for lanelet in root.findall("lanelet"):
        for ref in lanelet.findall("trafficLightRef"):
            governed = by_id[lanelet.get("id")].successors if lanelet.get("id") in by_id else ()
            lights.setdefault(ref.get("ref"), set()).update(governed)
    return lanes, polygons, {k: tuple(sorted(v)) for k, v in lights.items()}


def _light_states(light, num_samples: int, dt_s: float, where: str) -> np.ndarray:
    cycle = []
    for element in light.findall("cycle/cycleElement"):
        colour = (element.findtext("color") or "").strip()
        if colour not in LIGHT_COLOURS:
            raise SourceError(
                f"{where}: traffic light {light.get('id')}: colour {colour!r}; expected one of "
                f"{', '.join(LIGHT_COLOURS)}"
            )
        cycle += [LIGHT_COLOURS[colour]] * int(_float(element, "duration", where))
    if not cycle:
        raise SourceError(f"{where}: traffic light {light.get('id')}: no <cycle> elements")
    offset = int(float(light.findtext("cycle/timeOffset") or 0))
    steps = np.floor(np.arange(num_samples) * SIM_DT_S / dt_s + 1e-9).astype(int)  # a state holds until the next
    return np.array([cycle[(s - offset) % len(cycle)] for s in steps], dtype=np.int8)


def _shape_size(obstacle, where: str) -> tuple[float, float]:
    rect = obstacle.find("shape/rectangle")
    if rect is not None:
        return _float(rect, "length", where), _float(rect, "width", where)
    circle = obstacle.find("shape/circle")
    if circle is not None:
        d = 2.0 * _float(circle, "radius", where)
        return d, d
    poly = obstacle.find("shape/polygon")
    if poly is not None:
        pts = _points(poly, where)
        extent = pts.max(axis=0) - pts.min(axis=0)
        return float(extent.max()), float(extent.min())
    raise SourceError(f"{where}: no rectangle, circle or polygon <shape>")


def _states(obstacle, where: str) -> list[tuple[int, float, float, float, float]]:
    """(time step, x, y, orientation, speed) of the initial state and the trajectory; speed NaN where not logged."""
    out = []
    for state in [obstacle.find("initialState"), *obstacle.findall("trajectory/state")]:
        if state is None:
            continue
        speed = _float(state, "velocity/exact", where) if state.find("velocity/exact") is not None else float("nan")
        out.append(
            (
                int(_float(state, "time/exact", where)),
                _float(state, "position/point/x", where),
                _float(state, "position/point/y", where),
                _float(state, "orientation/exact", where),
                speed,
            )
        )
    return sorted(out)


def _obstacles(root):
    """(id, role, type, element) of every obstacle: 2020a's dynamic/static elements, 2018b's ``obstacle``."""
    for tag, role in (("dynamicObstacle", "dynamic"), ("staticObstacle", "static")):
        for ob in root.findall(tag):
            yield ob.get("id"), role, (ob.findtext("type") or "unknown").strip(), ob
    for ob in root.findall("obstacle"):
        yield ob.get("id"), (ob.findtext("role") or "").strip(), (ob.findtext("type") or "unknown").strip(), ob


def read_scenario(path: Path, ego: str = "auto") -> list[RecordedLog]:
    """One log per ego of a CommonRoad scenario file (see the module's rules)."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SourceError(f"{path}: not a readable XML file ({exc})") from None
    where = str(path)
    version = root.get("commonRoadVersion")
    if root.tag != "commonRoad" or version not in FORMATS:
        raise SourceError(
            f"{path}: a <{root.tag}> of format {version!r}; expected <commonRoad> of format {' or '.join(FORMATS)}"
        )
    dt_s = float(root.get("timeStepSize") or "nan")
    if not dt_s > 0:
        raise SourceError(f"{path}: timeStepSize {root.get('timeStepSize')!r}; expected a positive number of seconds")
    lanes, polygons, light_refs = read_map(root, where)
    tracks, last = {}, 0
    for oid, role, kind, ob in _obstacles(root):
        here = f"{where}: obstacle {oid}"
        states = _states(ob, here)
        if not states:
            raise SourceError(f"{here}: no <initialState>")
        tracks[oid] = (role, kind, _shape_size(ob, here), np.array(states, dtype=np.float64).reshape(-1, 5))
        last = max(last, int(states[-1][0]))
    num_samples = int(np.floor(last * dt_s / SIM_DT_S + 1e-9)) + 1
    times = np.arange(num_samples) * SIM_DT_S

    def on_axis(states):
        """(steps, (M, 3) poses, (M,) speeds) of a track on the 10 Hz axis."""
        t = states[:, 0] * dt_s
        inside = (times >= t[0] - 1e-9) & (times <= t[-1] + 1e-9)
        if len(t) == 1:
            return (
                np.flatnonzero(inside),
                np.repeat(states[:1, 1:4], inside.sum(), 0),
                np.repeat(states[:1, 4], inside.sum()),
            )
        return (
            np.flatnonzero(inside),
            resample(t, states[:, 1:4], times[inside]),
            np.interp(times[inside], t, states[:, 4]),
        )

    if ego == "auto":
        egos = [
            oid
            for oid, (role, kind, _, states) in tracks.items()
            if role == "dynamic" and kind in VEHICLES and on_axis(states)[0].size >= MIN_EGO_STEPS
        ]
    elif ego in tracks:
        egos = [ego]
    else:
        raise SourceError(f"{path}: no obstacle {ego!r} to take as the ego (obstacles: {', '.join(sorted(tracks))})")
    lights = tuple(
        RecordedLight(
            f"light:{light.get('id')}",
            light_refs.get(light.get("id"), ()),
            _light_states(light, num_samples, dt_s, where),
        )
        for light in root.findall("trafficLight")
        if light_refs.get(light.get("id"))
    )
    notes = [] if lights else ["no traffic lights in the source: TLC is 1"]
    if not any(lane.speed_limit_mps != 15.0 for lane in lanes):
        notes.append("no speed limits in the source: 15 m/s")
    logs = []
    for ego_id in egos:
        steps, centre, speed = on_axis(tracks[ego_id][3])
        ego_pose = np.zeros((num_samples, 3))
        ego_pose[steps] = centre_to_rear_axle(centre)
        ego_valid = np.zeros(num_samples, dtype=bool)
        ego_valid[steps] = True
        ego_velocity = None
        if np.isfinite(speed).all():  # the logged speed, along the orientation
            ego_velocity = np.zeros((num_samples, 2))
            ego_velocity[steps] = speed[:, None] * np.column_stack([np.cos(centre[:, 2]), np.sin(centre[:, 2])])
        rows = []
        for oid, (role, kind, (length, width), states) in tracks.items():
            if oid == ego_id:
                continue
            if role == "dynamic":
                idx, pose, speed = on_axis(states)
            else:
                idx, pose, speed = (
                    np.arange(num_samples),
                    np.repeat(states[:1, 1:4], num_samples, 0),
                    np.zeros(num_samples),
                )
            rows.append(
                {
                    "id": oid,
                    "type": TYPES.get(kind, AgentType.GENERIC_OBJECT),
                    "length_m": length,
                    "width_m": width,
                    "step": idx,
                    "x": pose[:, 0],
                    "y": pose[:, 1],
                    "heading": pose[:, 2],
                    "speed": speed if np.isfinite(speed).all() else None,
                }
            )
        logs.append(
            RecordedLog(
                "commonroad",
                root.get("benchmarkID") or path.stem,
                ego_id,
                times,
                ego_pose,
                ego_valid,
                ego_velocity,
                object_tracks(rows, num_samples),
                tuple(lanes),
                tuple(polygons),
                lights,
                tuple(notes),
                (str(path),),
            )
        )
    return logs
