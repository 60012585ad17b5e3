"""Recorded-driving files written here, with answers known: an Argoverse 2 scenario and map (pyarrow, json) and
CommonRoad scenarios (XML), each covering the conversion rules."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

SHARED = Path(__file__).resolve().parents[4] / "shared" / "data" / "real"


def _pts(xy) -> list[dict]:
    return [{"x": float(x), "y": float(y), "z": 0.0} for x, y in xy]


def write_av2(folder: Path, scenario_id: str = "fixture-1", steps: int = 110) -> Path:
    """A straight two-lane road along +x (lanes 1 -> 2, a bike lane beside), a drivable area, a crossing; the AV at
    10 m/s braking to a stop; a car ahead (no size: default), a bus, a pedestrian seen only from step 30, a
    riderless bicycle; returns the folder."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    folder.mkdir(parents=True, exist_ok=True)
    t = np.arange(steps) * 0.1
    speed = np.maximum(10.0 - 1.0 * np.maximum(t - 5.0, 0.0), 0.0)
    x_av = np.concatenate([[0.0], np.cumsum(speed[:-1] * 0.1)]) - 20.0
    rows = {
        k: []
        for k in (
            "observed",
            "track_id",
            "object_type",
            "object_category",
            "timestep",
            "position_x",
            "position_y",
            "heading",
            "velocity_x",
            "velocity_y",
        )
    }

    def track(tid, kind, xs, ys, vx, first=0):
        for k in range(first, steps):
            for key, value in (
                ("observed", True),
                ("track_id", tid),
                ("object_type", kind),
                ("object_category", 0),
                ("timestep", k),
                ("position_x", float(xs[k])),
                ("position_y", float(ys[k])),
                ("heading", 0.0),
                ("velocity_x", float(vx[k])),
                ("velocity_y", 0.0),
            ):
                rows[key].append(value)

    track("AV", "vehicle", x_av, np.zeros(steps), speed)
    track("car", "vehicle", x_av + 80.0, np.zeros(steps), speed)
    track("bus", "bus", np.full(steps, 60.0), np.full(steps, 3.5), np.zeros(steps))
    track("walker", "pedestrian", np.full(steps, 150.0), np.linspace(-8, 8, steps), np.zeros(steps), first=30)
    track("bike", "riderless_bicycle", np.full(steps, 40.0), np.full(steps, -4.0), np.zeros(steps))
    n = len(rows["timestep"])
    table = pa.table(
        {
            **rows,
            "scenario_id": [scenario_id] * n,
            "start_timestamp": [0.0] * n,
            "end_timestamp": [1.1e10] * n,
            "num_timestamps": [steps] * n,
            "focal_track_id": ["car"] * n,
            "city": ["fixture"] * n,
        }
    )
    pq.write_table(table, folder / f"scenario_{scenario_id}.parquet")
    lane = lambda lid, x0, x1, y, succ=(), pred=(), kind="VEHICLE", inter=False: {
        "id": lid,
        "is_intersection": inter,
        "lane_type": kind,
        "centerline": _pts([(x0, y), (x1, y)]),
        "left_lane_boundary": _pts([(x0, y + 1.75), (x1, y + 1.75)]),
        "right_lane_boundary": _pts([(x0, y - 1.75), (x1, y - 1.75)]),
        "left_lane_mark_type": "NONE",
        "right_lane_mark_type": "NONE",
        "left_neighbor_id": None,
        "right_neighbor_id": None,
        "predecessors": list(pred),
        "successors": list(succ),
    }
    segments = {
        "1": lane(1, -60.0, 100.0, 0.0, succ=[2]),
        "2": lane(2, 100.0, 260.0, 0.0, pred=[1], inter=True),
        "3": lane(3, -60.0, 260.0, 3.5),
        "9": lane(9, -60.0, 260.0, -3.5, kind="BIKE"),
    }
    ring = [(-60.0, -5.25), (260.0, -5.25), (260.0, 5.25), (-60.0, 5.25), (-60.0, -5.25)]  # closed, as AV2 writes it
    doc = {
        "lane_segments": segments,
        "drivable_areas": {"7": {"area_boundary": _pts(ring), "id": 7}},
        "pedestrian_crossings": {
            "5": {"edge1": _pts([(148, -6), (148, 6)]), "edge2": _pts([(152, -6), (152, 6)]), "id": 5}
        },
    }
    (folder / f"log_map_archive_{scenario_id}.json").write_text(json.dumps(doc))
    return folder


def _xml_points(points) -> str:
    return "".join(f"<point><x>{x:.4f}</x><y>{y:.4f}</y></point>" for x, y in points)


def _lanelet(lid, x0, x1, y, extra="", version="2020a", speed=None) -> str:
    left, right = [(x0, y + 1.75), (x1, y + 1.75)], [(x0, y - 1.75), (x1, y - 1.75)]
    if x1 < x0:  # a lanelet driven towards -x: its left bound lies at -y
        left, right = [(x0, y - 1.75), (x1, y - 1.75)], [(x0, y + 1.75), (x1, y + 1.75)]
    limit = f"<speedLimit>{speed}</speedLimit>" if speed is not None and version == "2018b" else ""
    kind = "<laneletType>urban</laneletType>" if version == "2020a" else ""
    return (
        f'<lanelet id="{lid}"><leftBound>{_xml_points(left)}</leftBound><rightBound>{_xml_points(right)}</rightBound>'
        f"{extra}{limit}{kind}</lanelet>"
    )


def _state(tag, t, x, y, h, v) -> str:
    return (
        f"<{tag}><position><point><x>{x:.4f}</x><y>{y:.4f}</y></point></position><orientation><exact>{h}</exact>"
        f"</orientation><time><exact>{t}</exact></time><velocity><exact>{v:.4f}</exact></velocity></{tag}>"
    )


def write_commonroad(path: Path, version: str = "2020a", dt_s: float = 0.1, steps: int = 100) -> Path:
    """An approach lanelet 1 along +x (speed sign 13.89 m/s, a light governing the junction lanelet 2 beyond it:
    red for 6 s, then green), an oncoming lanelet 3; the ego car 100 approaching at 8 m/s and stopping 5 m before
    the junction, creeping on from 5 s; a walking pedestrian (a circle), a parked car (static); returns the path."""
    t = np.arange(steps + 1) * dt_s
    x_stop = -5.0 - 1.461 - 4.5 / 2  # the ego's centre where its front stops 5 m before the line at x = 0
    x0 = x_stop - 8.0**2 / (2 * 2.0) - 8.0 * 0.5  # 0.5 s at 8 m/s, then 2 m/s^2 to a stop at x_stop
    xs, vs, x, v = [], [], x0, 8.0
    for k in range(steps + 1):
        xs.append(x), vs.append(v)
        a = 0.0 if t[k] < 0.5 else (-2.0 if v > 0 and t[k] < 5.0 else (1.5 if t[k] >= 5.0 else 0.0))
        v = max(0.0, v + a * dt_s)
        x += v * dt_s
    ego = (
        _state("initialState", 0, xs[0], 0.0, 0.0, vs[0])
        + "<trajectory>"
        + "".join(_state("state", k, xs[k], 0.0, 0.0, vs[k]) for k in range(1, steps + 1))
        + "</trajectory>"
    )
    walker = (
        _state("initialState", 0, 15.0, -8.0, 1.5708, 1.2)
        + "<trajectory>"
        + "".join(_state("state", k, 15.0, -8.0 + 1.2 * k * dt_s, 1.5708, 1.2) for k in range(1, steps + 1))
        + "</trajectory>"
    )
    parked = _state("initialState", 0, -40.0, -4.5, 0.0, 0.0)
    if version == "2020a":
        obstacles = (
            f'<dynamicObstacle id="100"><type>car</type><shape><rectangle><length>4.5</length><width>1.8</width>'
            f"</rectangle></shape>{ego}</dynamicObstacle>"
            f'<dynamicObstacle id="200"><type>pedestrian</type><shape><circle><radius>0.4</radius></circle>'
            f"</shape>{walker}</dynamicObstacle>"
            f'<staticObstacle id="300"><type>parkedVehicle</type><shape><rectangle><length>4.4</length>'
            f"<width>1.9</width></rectangle></shape>{parked}</staticObstacle>"
        )
        sign = (
            '<trafficSign id="40"><trafficSignElement><trafficSignID>274</trafficSignID>'
            "<additionalValue>13.89</additionalValue></trafficSignElement></trafficSign>"
        )
        light = (
            f'<trafficLight id="50"><cycle><cycleElement><duration>{int(round(6.0 / dt_s))}</duration><color>red</color></cycleElement>'
            f"<cycleElement><duration>{int(round(30.0 / dt_s))}</duration><color>green</color></cycleElement><timeOffset>0</timeOffset>"
            "</cycle></trafficLight>"
        )
        junction = (
            '<intersection id="60"><incoming id="61"><incomingLanelet ref="1"/><successorsStraight ref="2"/>'
            "</incoming></intersection>"
        )
        first = _lanelet(
            1,
            -100.0,
            0.0,
            0.0,
            '<successor ref="2"/><adjacentLeft ref="3" drivingDir="opposite"/>'
            '<trafficSignRef ref="40"/><trafficLightRef ref="50"/>',
        )
        network = first + _lanelet(2, 0.0, 30.0, 0.0, '<predecessor ref="1"/>') + _lanelet(3, 30.0, -100.0, 3.5)
        body = network + sign + light + junction + obstacles
    else:
        obstacles = (
            f'<obstacle id="100"><role>dynamic</role><type>car</type><shape><rectangle><length>4.5</length>'
            f"<width>1.8</width></rectangle></shape>{ego}</obstacle>"
            f'<obstacle id="300"><role>static</role><type>parkedVehicle</type><shape><rectangle>'
            f"<length>4.4</length><width>1.9</width></rectangle></shape>{parked}</obstacle>"
        )
        network = _lanelet(1, -100.0, 0.0, 0.0, '<successor ref="2"/>', version, speed=13.89) + _lanelet(
            2, 0.0, 30.0, 0.0, '<predecessor ref="1"/>', version
        )
        body = network + obstacles
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = (
        'author="evalkit tests" affiliation="evalkit" source="tests/scenarios/recorded/fixtures.py" date="2026-12-21"'
    )
    tags = (
        "<location><geoNameId>-999</geoNameId><gpsLatitude>999</gpsLatitude><gpsLongitude>999</gpsLongitude></location>"
    )
    if version == "2020a":
        tags += "<scenarioTags><urban/></scenarioTags>"
    path.write_text(
        f'<?xml version="1.0" ?><commonRoad benchmarkID="DEU_Fixture-1_1_T-1" commonRoadVersion="{version}" '
        f'timeStepSize="{dt_s}" {meta}{" tags=" + chr(34) + "urban" + chr(34) if version == "2018b" else ""}>'
        f"{tags}{body}</commonRoad>"
    )
    return path


def write_av2_sensor(folder: Path, seconds: float = 10.0) -> Path:
    """An Argoverse 2 sensor log: the ego heading north (yaw 90 degrees) at 5 m/s from (100, 200), poses at 50 Hz;
    sweeps at 10 Hz with +-0.3 ms of jitter, annotating a car 10 m ahead of the ego (in the ego frame, so it moves
    with it), a cone standing at (98, 260) in the city, a dog; a lane along +y. Returns the log folder."""
    import pyarrow as pa
    import pyarrow.feather as feather

    (folder / "map").mkdir(parents=True, exist_ok=True)
    quat = lambda yaw: (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    t0 = 315_000_000_000_000_000
    pose_t = t0 + np.round(np.arange(0, seconds + 0.02, 0.02) * 1e9).astype(np.int64)
    s = (pose_t - t0) * 1e-9
    qw, qx, qy, qz = quat(np.pi / 2)
    n = len(pose_t)
    feather.write_feather(
        pa.table(
            {
                "timestamp_ns": pose_t,
                "qw": [qw] * n,
                "qx": [qx] * n,
                "qy": [qy] * n,
                "qz": [qz] * n,
                "tx_m": np.full(n, 100.0),
                "ty_m": 200.0 + 5.0 * s,
                "tz_m": np.zeros(n),
            }
        ),
        folder / "city_SE3_egovehicle.feather",
    )
    jitter = np.tile([0, 300_000, -300_000, 0], 200)
    sweeps = (
        t0 + np.round(np.arange(0, seconds - 1e-9, 0.1) * 1e9).astype(np.int64) + jitter[: int(round(seconds * 10))]
    )
    rows = {
        k: []
        for k in (
            "timestamp_ns",
            "track_uuid",
            "category",
            "length_m",
            "width_m",
            "height_m",
            "qw",
            "qx",
            "qy",
            "qz",
            "tx_m",
            "ty_m",
            "tz_m",
            "num_interior_pts",
        )
    }
    for ts in sweeps:
        ego_y = 200.0 + 5.0 * (ts - t0) * 1e-9
        cone_x, cone_y = 260.0 - ego_y, 100.0 - 98.0  # the city point (98, 260) in the ego frame (x north, y west)
        for uuid, cat, size, (x, y), yaw in (
            ("car", "REGULAR_VEHICLE", (4.6, 1.9), (10.0, 0.0), 0.0),
            ("cone", "CONSTRUCTION_CONE", (0.4, 0.4), (cone_x, cone_y), 0.0),
            ("dog", "DOG", (0.8, 0.3), (5.0, 6.0), 0.5),
        ):
            w, a, b, c = quat(yaw)
            for key, value in (
                ("timestamp_ns", int(ts)),
                ("track_uuid", uuid),
                ("category", cat),
                ("length_m", size[0]),
                ("width_m", size[1]),
                ("height_m", 1.5),
                ("qw", w),
                ("qx", a),
                ("qy", b),
                ("qz", c),
                ("tx_m", x),
                ("ty_m", y),
                ("tz_m", 0.0),
                ("num_interior_pts", 10),
            ):
                rows[key].append(value)
    feather.write_feather(pa.table(rows), folder / "annotations.feather")
    lane = {
        "id": 1,
        "is_intersection": False,
        "lane_type": "VEHICLE",
        "centerline": _pts([(100, 150), (100, 400)]),
        "left_lane_boundary": _pts([(98.25, 150), (98.25, 400)]),
        "right_lane_boundary": _pts([(101.75, 150), (101.75, 400)]),
        "left_lane_mark_type": "NONE",
        "right_lane_mark_type": "NONE",
        "left_neighbor_id": None,
        "right_neighbor_id": None,
        "predecessors": [],
        "successors": [],
    }
    ring = [(95.0, 150.0), (105.0, 150.0), (105.0, 400.0), (95.0, 400.0)]
    doc = {
        "lane_segments": {"1": lane},
        "drivable_areas": {"2": {"area_boundary": _pts(ring), "id": 2}},
        "pedestrian_crossings": {},
    }
    (folder / "map" / f"log_map_archive_{folder.name}____FIX_city_1.json").write_text(json.dumps(doc))
    return folder
