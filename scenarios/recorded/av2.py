"""Argoverse 2 Motion Forecasting scenarios (``scenario_ID.parquet`` + ``log_map_archive_ID.json``), read with
pyarrow and json (the format as the ``av2`` package documents and writes it; ``tests/scenarios/recorded`` checks
this reader against ``av2``'s own in a venv of its own).

The rules of this source:

* **Time:** the ``timestep`` column, 10 Hz (110 steps, 11 s).
* **The ego** is the track ``AV``; its positions are the ego-vehicle frame's origin, the rear axle (Argoverse's
  convention), so they are taken as they are, and so is its logged velocity; the vehicle's size is not in the data
  and the scored ego box is evalkit's (NAVSIM's) for every source.
* **Objects** keep their centroid positions and headings; motion forecasting has no sizes, so
  :data:`~evalkit.scenarios.recorded.log.DEFAULT_SIZE_M` by type (a bus: 12 x 2.6 m). Types: vehicle, bus ->
  vehicle; pedestrian -> pedestrian; cyclist, motorcyclist, riderless_bicycle -> bicycle; static, background,
  construction, unknown -> generic object. Unobserved steps are not valid; speeds are the logged velocities'
  magnitudes.
* **Map:** vehicle and bus lane segments (bike lanes are left out of the lanes; the drivable area still covers
  them) with their boundaries, successors, predecessors and same-direction neighbours; ``is_intersection`` makes a
  lane a connector with an intersection polygon; drivable areas as drivable-area polygons; pedestrian crossings as
  crosswalks. No speed limits (15 m/s, NAVSIM's fallback) and no traffic lights (TLC is 1).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from evalkit.core.constants import SIM_DT_S
from evalkit.core.scene import MapPolygon, PolygonKind
from evalkit.core.types import AV2_TYPES, AgentType
from evalkit.scenarios.recorded.log import ARGO_FUSION, RecordedLog, object_tracks
from evalkit.scenarios.recorded.maps import clean_ring, group_roadblocks, intersection_polygons, lane_from_boundaries

EGO_TRACK_ID = "AV"
TYPES = AV2_TYPES
DRIVEN_LANE_TYPES = ("VEHICLE", "BUS")
COLUMNS = (
    "track_id",
    "object_type",
    "timestep",
    "position_x",
    "position_y",
    "heading",
    "velocity_x",
    "velocity_y",
    "observed",
    "scenario_id",
)


class SourceError(ValueError):
    """A source file that cannot be read; the message names the file and what is wrong."""


def scenario_files(path: Path) -> list[tuple[Path, Path]]:
    """(scenario parquet, map json) pairs under ``path`` (a scenario folder, a folder of them, or the parquet)."""
    path = Path(path)
    parquets = [path] if path.suffix == ".parquet" else sorted(path.rglob("scenario_*.parquet"))
    out = []
    for parquet in parquets:
        maps = sorted(parquet.parent.glob("log_map_archive_*.json"))
        if len(maps) != 1:
            raise SourceError(f"{parquet}: expected one log_map_archive_*.json beside it, found {len(maps)}")
        out.append((parquet, maps[0]))
    if not out:
        raise SourceError(f"{path}: no Argoverse 2 scenario (scenario_*.parquet) found")
    return out


def _points(items, where: str) -> np.ndarray:
    try:
        return np.array([[float(p["x"]), float(p["y"])] for p in items], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise SourceError(f"{where}: expected a list of {{x, y, z}} points ({exc})") from None


def map_elements(path: Path) -> dict:
    """What an Argoverse 2 map archive holds, as read (world frame [m]): ``lanes`` {id: {lane_type,
    is_intersection, centerline, left, right (P, 2), successors, predecessors, left_neighbor, right_neighbor}},
    ``drivable_areas`` {id: (P, 2) ring as written} and ``crossings`` {id: (edge1, edge2)}."""
    try:
        doc = json.loads(Path(path).read_text())
        segments, areas, crossings = doc["lane_segments"], doc["drivable_areas"], doc["pedestrian_crossings"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise SourceError(f"{path}: not an Argoverse 2 map archive ({type(exc).__name__}: {exc})") from None
    ref = lambda i: None if i is None else str(i)
    lanes = {}
    for key, seg in segments.items():
        where = f"{path}: lane_segments[{key}]"
        try:
            lanes[str(key)] = {
                "lane_type": str(seg["lane_type"]),
                "is_intersection": bool(seg["is_intersection"]),
                "centerline": _points(seg["centerline"], where) if "centerline" in seg else None,
                "left": _points(seg["left_lane_boundary"], where),
                "right": _points(seg["right_lane_boundary"], where),
                "successors": [str(i) for i in seg.get("successors") or []],
                "predecessors": [str(i) for i in seg.get("predecessors") or []],
                "left_neighbor": ref(seg.get("left_neighbor_id")),
                "right_neighbor": ref(seg.get("right_neighbor_id")),
            }
        except KeyError as exc:
            raise SourceError(f"{where}: field {exc} missing") from None
    return {
        "lanes": lanes,
        "drivable_areas": {
            str(k): _points(a["area_boundary"], f"{path}: drivable_areas[{k}]") for k, a in areas.items()
        },
        "crossings": {
            str(k): (
                _points(c["edge1"], f"{path}: pedestrian_crossings[{k}]"),
                _points(c["edge2"], f"{path}: pedestrian_crossings[{k}]"),
            )
            for k, c in crossings.items()
        },
    }


def read_map(path: Path) -> tuple[list, list[MapPolygon]]:
    """(lanes, polygons) of an Argoverse 2 map archive (world frame, metres; see the module's rules)."""
    elements = map_elements(path)
    driven = {k: v for k, v in elements["lanes"].items() if v["lane_type"] in DRIVEN_LANE_TYPES}
    lanes = []
    for key, seg in driven.items():
        keep = lambda ids: [i for i in ids if i in driven]
        neighbour = lambda i: i if i in driven else None
        try:
            lanes.append(
                lane_from_boundaries(
                    key,
                    seg["left"],
                    seg["right"],
                    centerline=seg["centerline"],
                    is_connector=seg["is_intersection"],
                    successors=keep(seg["successors"]),
                    predecessors=keep(seg["predecessors"]),
                    left_neighbor=neighbour(seg["left_neighbor"]),
                    right_neighbor=neighbour(seg["right_neighbor"]),
                )
            )
        except ValueError as exc:
            raise SourceError(f"{path}: {exc}") from None
    lanes = group_roadblocks(lanes)
    polygons = intersection_polygons(lanes)
    for key, area in elements["drivable_areas"].items():
        ring = clean_ring(area)
        if len(ring) >= 3:
            polygons.append(MapPolygon(f"drivable:{key}", PolygonKind.DRIVABLE_AREA, ring))
    for key, (edge1, edge2) in elements["crossings"].items():
        ring = clean_ring(np.vstack([edge1, edge2[::-1]]))
        if len(ring) >= 3:
            polygons.append(MapPolygon(f"crosswalk:{key}", PolygonKind.CROSSWALK, ring))
    return lanes, polygons


def track_elements(parquet: Path) -> tuple[str, int, dict[str, dict]]:
    """(scenario id, number of 10 Hz steps, {track id: {type, step, x, y, heading, vx, vy}}) of a scenario table,
    as read: ``type`` the source's object type, the arrays over the track's rows in table order."""
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(parquet, columns=list(COLUMNS)).to_pydict()
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged or foreign file
        raise SourceError(f"{parquet}: not an Argoverse 2 scenario table ({type(exc).__name__}: {exc})") from None
    steps = np.asarray(table["timestep"], dtype=int)
    if len(steps) == 0:
        raise SourceError(f"{parquet}: the scenario has no rows")
    by_track: dict[str, list[int]] = {}
    for i, track in enumerate(table["track_id"]):
        by_track.setdefault(str(track), []).append(i)
    col = {
        k: np.asarray(table[k], dtype=np.float64)
        for k in ("position_x", "position_y", "heading", "velocity_x", "velocity_y")
    }
    tracks = {}
    for track, rows in by_track.items():
        idx = np.array(rows)
        tracks[track] = {
            "type": str(table["object_type"][idx[0]]),
            "step": steps[idx],
            "x": col["position_x"][idx],
            "y": col["position_y"][idx],
            "heading": col["heading"][idx],
            "vx": col["velocity_x"][idx],
            "vy": col["velocity_y"][idx],
        }
    return str(table["scenario_id"][0]), int(steps.max()) + 1, tracks


def read_scenario(parquet: Path, map_path: Path) -> RecordedLog:
    """One motion-forecasting scenario as a :class:`RecordedLog` (see the module's rules)."""
    scenario_id, num_samples, tracks = track_elements(parquet)
    if EGO_TRACK_ID not in tracks:
        raise SourceError(f"{parquet}: no track {EGO_TRACK_ID!r} (the autonomous vehicle)")
    ego = tracks[EGO_TRACK_ID]
    ego_pose = np.zeros((num_samples, 3))
    ego_valid = np.zeros(num_samples, dtype=bool)
    ego_velocity = np.zeros((num_samples, 2))
    ego_pose[ego["step"]] = np.column_stack([ego["x"], ego["y"], ego["heading"]])
    ego_valid[ego["step"]] = True
    ego_velocity[ego["step"]] = np.column_stack([ego["vx"], ego["vy"]])
    rows, unknown = [], set()
    for track, tr in tracks.items():
        if track == EGO_TRACK_ID:
            continue
        if tr["type"] not in TYPES:
            unknown.add(tr["type"])
        rows.append(
            {
                "id": track,
                "type": TYPES.get(tr["type"], AgentType.GENERIC_OBJECT),
                "bus": tr["type"] == "bus",
                "length_m": None,
                "width_m": None,
                "step": tr["step"],
                "x": tr["x"],
                "y": tr["y"],
                "heading": tr["heading"],
                "speed": np.hypot(tr["vx"], tr["vy"]),
            }
        )
    lanes, polygons = read_map(map_path)
    notes = [
        "no traffic lights in the source: TLC is 1",
        "no speed limits in the source: 15 m/s",
        "object sizes: per-type defaults (the source has none)",
        "ego size: the Argoverse 2 Ford Fusion Hybrid, 4.872 x 1.852 m (the source has none)",
    ]
    if unknown:
        notes.append(f"object types taken as generic objects: {', '.join(sorted(unknown))}")
    return RecordedLog(
        "av2",
        scenario_id,
        EGO_TRACK_ID,
        np.arange(num_samples) * SIM_DT_S,
        ego_pose,
        ego_valid,
        ego_velocity,
        object_tracks(rows, num_samples),
        tuple(lanes),
        tuple(polygons),
        (),
        ARGO_FUSION,
        tuple(notes),
        (str(parquet), str(map_path)),
    )
