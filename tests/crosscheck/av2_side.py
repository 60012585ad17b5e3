"""``python av2_side.py DIR`` in a venv with ``av2``: every Argoverse 2 input of ``DIR/inputs.json`` (scenarios and
sensor logs) read with av2's own API, written to ``DIR/av2.json`` and ``DIR/av2-sensor.json`` in the canonical form
(standard library, numpy and av2 only)."""

import json
import sys
from pathlib import Path

import numpy as np
from av2.datasets.motion_forecasting.scenario_serialization import load_argoverse_scenario_parquet
from av2.map.map_api import ArgoverseStaticMap
from av2.structures.cuboid import CuboidList
from av2.utils.io import read_city_SE3_ego


def _xy(points) -> list:
    return [[float(p[0]), float(p[1])] for p in points]


def read(folder: Path) -> dict:
    (parquet,) = sorted(folder.glob("scenario_*.parquet"))
    (map_path,) = sorted(folder.glob("log_map_archive_*.json"))
    scenario = load_argoverse_scenario_parquet(parquet)
    tracks = {}
    for track in scenario.tracks:
        states = track.object_states
        tracks[str(track.track_id)] = {
            "type": track.object_type.value,
            "step": [int(s.timestep) for s in states],
            "x": [float(s.position[0]) for s in states],
            "y": [float(s.position[1]) for s in states],
            "heading": [float(s.heading) for s in states],
            "vx": [float(s.velocity[0]) for s in states],
            "vy": [float(s.velocity[1]) for s in states],
        }
    static_map = ArgoverseStaticMap.from_json(map_path)
    ref = lambda i: None if i is None else str(i)
    lanes = {
        str(k): {
            "lane_type": seg.lane_type.value,
            "is_intersection": bool(seg.is_intersection),
            "left": _xy(seg.left_lane_boundary.xyz),
            "right": _xy(seg.right_lane_boundary.xyz),
            "successors": [str(i) for i in seg.successors],
            "predecessors": [str(i) for i in seg.predecessors],
            "left_neighbor": ref(seg.left_neighbor_id),
            "right_neighbor": ref(seg.right_neighbor_id),
        }
        for k, seg in static_map.vector_lane_segments.items()
    }
    areas = {str(k): _xy(area.xyz) for k, area in static_map.vector_drivable_areas.items()}
    crossings = {
        str(k): [_xy(c.edge1.xyz), _xy(c.edge2.xyz)] for k, c in static_map.vector_pedestrian_crossings.items()
    }
    return {
        "scenario_id": scenario.scenario_id,
        "tracks": tracks,
        "lanes": lanes,
        "drivable_areas": areas,
        "crossings": crossings,
    }


def _yaw(rotation) -> float:
    return float(np.arctan2(rotation[1, 0], rotation[0, 0]))


def read_sensor_log(folder: Path) -> dict:
    """The annotations (in the sweep's ego frame, in file order) and the ego poses (city frame, by time)."""
    cuboids = CuboidList.from_feather(folder / "annotations.feather").cuboids
    poses = read_city_SE3_ego(folder)
    times = sorted(poses)
    return {
        "annotations": {
            "timestamp_ns": [int(c.timestamp_ns) for c in cuboids],
            "category": [str(c.category) for c in cuboids],
            "length_m": [float(c.length_m) for c in cuboids],
            "width_m": [float(c.width_m) for c in cuboids],
            "x": [float(c.xyz_center_m[0]) for c in cuboids],
            "y": [float(c.xyz_center_m[1]) for c in cuboids],
            "yaw": [_yaw(c.dst_SE3_object.rotation) for c in cuboids],
        },
        "poses": {
            "timestamp_ns": [int(t) for t in times],
            "x": [float(poses[t].translation[0]) for t in times],
            "y": [float(poses[t].translation[1]) for t in times],
            "yaw": [_yaw(poses[t].rotation) for t in times],
        },
    }


if __name__ == "__main__":
    out = Path(sys.argv[1])
    inputs = json.loads((out / "inputs.json").read_text())
    (out / "av2.json").write_text(json.dumps({name: read(Path(p)) for name, p in inputs["av2"].items()}))
    sensor = {name: read_sensor_log(Path(p)) for name, p in inputs["av2-sensor"].items()}
    (out / "av2-sensor.json").write_text(json.dumps(sensor))
