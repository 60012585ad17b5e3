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

from evalkit.core.constants import EGO_REAR_AXLE_TO_CENTER_M, SIM_DT_S
from evalkit.core.scene import EgoFootprint, MapPolygon, PolygonKind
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


def _states(obstacle, where: str) -> np.ndarray:
    """(M, 5) time step, x, y, orientation, speed of the initial state and the trajectory, by time; speed NaN where
    a state has none."""
    out = []
    for state in [obstacle.find("initialState"), *obstacle.findall("trajectory/state")]:
        if state is None:
            continue
        speed = _float(state, "velocity/exact", where) if state.find("velocity/exact") is not None else float("nan")
        out.append(
            (
                _float(state, "time/exact", where),
                _float(state, "position/point/x", where),
                _float(state, "position/point/y", where),
                _float(state, "orientation/exact", where),
                speed,
            )
        )
    if not out:
        raise SourceError(f"{where}: no <initialState>")
    return np.array(sorted(out), dtype=np.float64).reshape(-1, 5)


def _obstacles(root):
    """(id, role, type, element) of every obstacle: 2020a's dynamic/static elements, 2018b's ``obstacle``."""
    for tag, role in (("dynamicObstacle", "dynamic"), ("staticObstacle", "static")):
        for ob in root.findall(tag):
            yield ob.get("id"), role, (ob.findtext("type") or "unknown").strip(), ob
    for ob in root.findall("obstacle"):
        yield ob.get("id"), (ob.findtext("role") or "").strip(), (ob.findtext("type") or "unknown").strip(), ob


def _adjacent(lanelet, tag: str):
    node = lanelet.find(tag)
    return None if node is None else (node.get("ref"), node.get("drivingDir"))


def _lanelets(root, where: str) -> dict[str, dict]:
    out = {}
    for lanelet in root.findall("lanelet"):
        lid = lanelet.get("id")
        here = f"{where}: lanelet {lid}"
        if lanelet.find("leftBound") is None or lanelet.find("rightBound") is None:
            raise SourceError(f"{here}: a lanelet needs <leftBound> and <rightBound>")
        refs = lambda tag, node=lanelet: [r.get("ref") for r in node.findall(tag)]
        out[lid] = {
            "left": _points(lanelet.find("leftBound"), here),
            "right": _points(lanelet.find("rightBound"), here),
            "types": sorted(t.text.strip() for t in lanelet.findall("laneletType") if t.text),
            "successors": refs("successor"),
            "predecessors": refs("predecessor"),
            "adjacent_left": _adjacent(lanelet, "adjacentLeft"),
            "adjacent_right": _adjacent(lanelet, "adjacentRight"),
            "speed_limit": _float(lanelet, "speedLimit", here) if lanelet.find("speedLimit") is not None else None,
            "sign_refs": refs("trafficSignRef"),
            "light_refs": refs("trafficLightRef"),
        }
    return out


def _lights(root, where: str) -> dict[str, dict]:
    out = {}
    for light in root.findall("trafficLight"):
        cycle = []
        for element in light.findall("cycle/cycleElement"):
            colour = (element.findtext("color") or "").strip()
            if colour not in LIGHT_COLOURS:
                raise SourceError(
                    f"{where}: traffic light {light.get('id')}: colour {colour!r}; expected one of "
                    f"{', '.join(LIGHT_COLOURS)}"
                )
            cycle.append((colour, int(_float(element, "duration", where))))
        if not cycle:
            raise SourceError(f"{where}: traffic light {light.get('id')}: no <cycle> elements")
        out[light.get("id")] = {"cycle": cycle, "offset": int(float(light.findtext("cycle/timeOffset") or 0))}
    return out


def scenario_elements(path: Path) -> dict:
    """What a CommonRoad file holds, as read (its frame, metres, radians, time steps): ``version``, ``dt_s``,
    ``benchmark_id``, ``lanelets`` {id: {left, right (P, 2), types, successors, predecessors, adjacent_left /
    adjacent_right (ref, drivingDir) or None, speed_limit, sign_refs, light_refs}}, ``signs`` {id: [(sign id,
    value)]}, ``lights`` {id: {cycle [(colour, duration in steps)], offset}}, ``intersections`` {id: [(incoming lanelet
    ids, successor lanelet ids)]} and ``obstacles`` {id: {role, type, size (length, width), states (M, 5)}}."""
    path = Path(path)
    try:
        root = ET.parse(path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise SourceError(f"{path}: not a readable XML file ({exc})") from None
    where, version = str(path), root.get("commonRoadVersion")
    if root.tag != "commonRoad" or version not in FORMATS:
        raise SourceError(
            f"{path}: a <{root.tag}> of format {version!r}; expected <commonRoad> of format {' or '.join(FORMATS)}"
        )
    dt_s = float(root.get("timeStepSize") or "nan")
    if not dt_s > 0:
        raise SourceError(f"{path}: timeStepSize {root.get('timeStepSize')!r}; expected a positive number of seconds")
    signs = {
        sign.get("id"): [
            (
                (e.findtext("trafficSignID") or "").strip(),
                None if e.findtext("additionalValue") is None else float(e.findtext("additionalValue")),
            )
            for e in sign.findall("trafficSignElement")
        ]
        for sign in root.findall("trafficSign")
    }
    intersections = {
        inter.get("id"): [
            (
                [r.get("ref") for r in inc.findall("incomingLanelet")],
                [
                    r.get("ref")
                    for tag in ("successorsRight", "successorsStraight", "successorsLeft")
                    for r in inc.findall(tag)
                ],
            )
            for inc in inter.findall("incoming")
        ]
        for inter in root.findall("intersection")
    }
    obstacles = {}
    for oid, role, kind, ob in _obstacles(root):
        here = f"{where}: obstacle {oid}"
        obstacles[oid] = {"role": role, "type": kind, "size": _shape_size(ob, here), "states": _states(ob, here)}
    return {
        "version": version,
        "dt_s": dt_s,
        "benchmark_id": root.get("benchmarkID") or path.stem,
        "lanelets": _lanelets(root, where),
        "signs": signs,
        "lights": _lights(root, where),
        "intersections": intersections,
        "obstacles": obstacles,
    }


def read_map(elements: dict, where: str):
    """(lanes, polygons, light references {light id: governed lane ids}) of a scenario's lanelet network."""
    connectors = {
        s for incomings in elements["intersections"].values() for _, successors in incomings for s in successors
    }
    speed_signs = {
        sid: value
        for sid, items in elements["signs"].items()
        for kind, value in items
        if kind in SPEED_SIGNS and value is not None
    }
    lanelets = elements["lanelets"]
    driven = {lid: ll for lid, ll in lanelets.items() if not set(ll["types"]) & set(NOT_DRIVEN)}
    crossings = [
        MapPolygon(f"crosswalk:{lid}", PolygonKind.CROSSWALK, np.vstack([ll["left"], ll["right"][::-1]]))
        for lid, ll in lanelets.items()
        if "crosswalk" in ll["types"]
    ]
    same = lambda adj: adj[0] if adj is not None and adj[1] == "same" and adj[0] in driven else None
    lanes = []
    for lid, ll in driven.items():
        limit = next((speed_signs[s] for s in ll["sign_refs"] if s in speed_signs), ll["speed_limit"])
        left, right = ll["left"], ll["right"]
        try:
            lanes.append(
                lane_from_boundaries(
                    lid,
                    left,
                    right,
                    centerline=(left + right) / 2.0 if len(left) == len(right) else None,
                    speed_limit_mps=limit,
                    is_connector=lid in connectors or "intersection" in ll["types"],
                    successors=[s for s in ll["successors"] if s in driven],
                    predecessors=[s for s in ll["predecessors"] if s in driven],
                    left_neighbor=same(ll["adjacent_left"]),
                    right_neighbor=same(ll["adjacent_right"]),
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
    by_id = {lane.id: lane for lane in lanes}
    lights: dict[str, set] = {}
    for lid, ll in lanelets.items():
        for ref in ll["light_refs"]:
            lights.setdefault(ref, set()).update(by_id[lid].successors if lid in by_id else ())
    return lanes, polygons, {k: tuple(sorted(v)) for k, v in lights.items()}


def _light_states(light: dict, num_samples: int, dt_s: float) -> np.ndarray:
    cycle = [LIGHT_COLOURS[colour] for colour, duration in light["cycle"] for _ in range(duration)]
    steps = np.floor(np.arange(num_samples) * SIM_DT_S / dt_s + 1e-9).astype(int)  # a state holds until the next
    return np.array([cycle[(s - light["offset"]) % len(cycle)] for s in steps], dtype=np.int8)


def read_scenario(path: Path, ego: str = "auto") -> list[RecordedLog]:
    """One log per ego of a CommonRoad scenario file (see the module's rules)."""
    path = Path(path)
    elements = scenario_elements(path)
    where, dt_s = str(path), elements["dt_s"]
    lanes, polygons, light_refs = read_map(elements, where)
    tracks = {oid: (ob["role"], ob["type"], ob["size"], ob["states"]) for oid, ob in elements["obstacles"].items()}
    last = max((int(ob["states"][-1, 0]) for ob in elements["obstacles"].values()), default=0)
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
        RecordedLight(f"light:{lid}", light_refs[lid], _light_states(light, num_samples, dt_s))
        for lid, light in elements["lights"].items()
        if light_refs.get(lid)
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
                elements["benchmark_id"],
                ego_id,
                times,
                ego_pose,
                ego_valid,
                ego_velocity,
                object_tracks(rows, num_samples),
                tuple(lanes),
                tuple(polygons),
                lights,
                EgoFootprint(*tracks[ego_id][2], EGO_REAR_AXLE_TO_CENTER_M),
                tuple(notes),
                (str(path),),
            )
        )
    return logs
