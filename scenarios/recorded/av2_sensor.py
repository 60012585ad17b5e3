"""Argoverse 2 Sensor Dataset logs (``annotations.feather``, ``city_SE3_egovehicle.feather``, ``map/``), read with
pyarrow (the format as the ``av2`` package documents it). No sensor data is read: the annotated cuboids are the
objects, the poses the ego.

The rules of this source:

* **Time:** a 10 Hz axis from the first annotated sweep to the last; each step takes the sweep nearest to it (the
  sweeps are 99.5-100.2 ms apart, so never more than a few milliseconds away).
* **The ego:** the ego-vehicle poses (logged at about 165 Hz) resampled to the steps' times: x and y linear in time,
  the yaw (from the pose's quaternion) along the shortest arc. The pose's origin is the rear axle (Argoverse's
  ego-vehicle frame), taken as it is; velocity and acceleration from the resampled positions
  (:mod:`~evalkit.scenarios.recorded.kinematics`).
* **Objects:** the annotated cuboids, given in the ego-vehicle frame of their sweep, moved into the city frame by the
  ego pose at the sweep's time; their yaw from their quaternion; their length and width as annotated; speeds from
  their positions. An object is valid at the steps whose sweep annotates it. Categories: regular and large vehicles,
  buses, trucks, trailers -> vehicle; pedestrians, strollers, wheelchairs, signallers -> pedestrian; bicycles,
  motorcycles and their riders, wheeled devices and riders -> bicycle; construction cones -> traffic cone;
  construction barrels, bollards -> barrier; signs and anything else -> generic object.
* **Map:** the log's ``log_map_archive_*.json``, read by the Motion Forecasting rules
  (:func:`~evalkit.scenarios.recorded.av2.read_map`); no lights, no speed limits.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from evalkit.core.constants import SIM_DT_S
from evalkit.core.types import AgentType
from evalkit.scenarios.recorded.av2 import SourceError, read_map
from evalkit.scenarios.recorded.kinematics import resample
from evalkit.scenarios.recorded.log import ARGO_FUSION, RecordedLog, object_tracks

VEHICLES = (
    "REGULAR_VEHICLE",
    "LARGE_VEHICLE",
    "BUS",
    "BOX_TRUCK",
    "TRUCK",
    "TRUCK_CAB",
    "VEHICULAR_TRAILER",
    "SCHOOL_BUS",
    "ARTICULATED_BUS",
    "MESSAGE_BOARD_TRAILER",
    "RAILED_VEHICLE",
)
TYPES = {
    **{c: AgentType.VEHICLE for c in VEHICLES},
    **{c: AgentType.PEDESTRIAN for c in ("PEDESTRIAN", "STROLLER", "WHEELCHAIR", "OFFICIAL_SIGNALER")},
    **{
        c: AgentType.BICYCLE
        for c in ("BICYCLE", "BICYCLIST", "MOTORCYCLE", "MOTORCYCLIST", "WHEELED_DEVICE", "WHEELED_RIDER")
    },
    "CONSTRUCTION_CONE": AgentType.TRAFFIC_CONE,
    "CONSTRUCTION_BARREL": AgentType.BARRIER,
    "BOLLARD": AgentType.BARRIER,
}
ANNOTATION_COLUMNS = (
    "timestamp_ns",
    "track_uuid",
    "category",
    "length_m",
    "width_m",
    "qw",
    "qx",
    "qy",
    "qz",
    "tx_m",
    "ty_m",
)
POSE_COLUMNS = ("timestamp_ns", "qw", "qx", "qy", "qz", "tx_m", "ty_m")


def yaw_of(qw, qx, qy, qz) -> np.ndarray:
    """The rotation about z [rad] of unit quaternions (w, x, y, z)."""
    qw, qx, qy, qz = (np.asarray(v, dtype=np.float64) for v in (qw, qx, qy, qz))
    return np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def log_folders(path: Path) -> list[Path]:
    """The log folders under ``path`` (one holding ``annotations.feather``, or a folder of them)."""
    path = Path(path)
    found = sorted(p.parent for p in path.rglob("annotations.feather")) if path.is_dir() else []
    if not found:
        raise SourceError(f"{path}: no Argoverse 2 sensor log (a folder with annotations.feather) found")
    return found


def _table(path: Path, columns: tuple[str, ...]) -> dict:
    import pyarrow.feather as feather

    if not path.is_file():
        raise SourceError(
            f"{path}: missing (an Argoverse 2 sensor log has annotations.feather, city_SE3_egovehicle.feather and map/)"
        )
    try:
        return feather.read_table(path, columns=list(columns)).to_pydict()
    except Exception as exc:  # noqa: BLE001 - pyarrow raises several types for a damaged or foreign file
        raise SourceError(
            f"{path}: not an Argoverse 2 table with columns {', '.join(columns)} ({type(exc).__name__}: {exc})"
        ) from None


def log_elements(folder: Path) -> dict:
    """What a sensor log holds, as read: ``annotations`` (per row: ``timestamp_ns``, ``track_uuid``, ``category``,
    ``length_m``, ``width_m``, and the cuboid's ``x``, ``y`` [m] and ``yaw`` [rad] in the ego-vehicle frame of its
    sweep), ``poses`` (per row: ``timestamp_ns`` and the ego's city ``x``, ``y``, ``yaw``) and the ``map`` file."""
    folder = Path(folder)
    ann = _table(folder / "annotations.feather", ANNOTATION_COLUMNS)
    poses = _table(folder / "city_SE3_egovehicle.feather", POSE_COLUMNS)
    maps = sorted((folder / "map").glob("log_map_archive_*.json"))
    if len(maps) != 1:
        raise SourceError(f"{folder / 'map'}: expected one log_map_archive_*.json, found {len(maps)}")
    yaw = lambda table: yaw_of(*(table[k] for k in ("qw", "qx", "qy", "qz")))
    as_float = lambda table, key: np.asarray(table[key], dtype=np.float64)
    return {
        "annotations": {
            "timestamp_ns": np.asarray(ann["timestamp_ns"], dtype=np.int64),
            "track_uuid": [str(u) for u in ann["track_uuid"]],
            "category": [str(c) for c in ann["category"]],
            "length_m": as_float(ann, "length_m"),
            "width_m": as_float(ann, "width_m"),
            "x": as_float(ann, "tx_m"),
            "y": as_float(ann, "ty_m"),
            "yaw": yaw(ann),
        },
        "poses": {
            "timestamp_ns": np.asarray(poses["timestamp_ns"], dtype=np.int64),
            "x": as_float(poses, "tx_m"),
            "y": as_float(poses, "ty_m"),
            "yaw": yaw(poses),
        },
        "map": maps[0],
    }


def read_log(folder: Path) -> RecordedLog:
    """One sensor log as a :class:`RecordedLog` (see the module's rules)."""
    folder = Path(folder)
    elements = log_elements(folder)
    ann, poses, maps = elements["annotations"], elements["poses"], [elements["map"]]
    sweeps = np.unique(np.asarray(ann["timestamp_ns"], dtype=np.int64))
    if len(sweeps) < 2:
        raise SourceError(f"{folder / 'annotations.feather'}: fewer than 2 annotated sweeps")
    num_samples = int(np.floor((sweeps[-1] - sweeps[0]) * 1e-9 / SIM_DT_S + 0.5)) + 1
    step_ns = sweeps[0] + np.round(np.arange(num_samples) * SIM_DT_S * 1e9).astype(np.int64)
    nearest = np.abs(sweeps[None, :] - step_ns[:, None]).argmin(axis=1)  # the sweep each step takes
    pose_t = np.asarray(poses["timestamp_ns"], dtype=np.int64)
    order = np.argsort(pose_t)
    pose_t = pose_t[order]
    keep = np.concatenate([[True], np.diff(pose_t) > 0])
    pose_xyh = np.column_stack([poses["x"][order], poses["y"][order], poses["yaw"][order]])[keep]
    t0 = pose_t[keep][0]
    pose_at = lambda ns: resample((pose_t[keep] - t0) * 1e-9, pose_xyh, (np.asarray(ns) - t0) * 1e-9)
    ego_pose = pose_at(sweeps[nearest])
    sweep_pose = pose_at(sweeps)
    step_of_sweep = np.full(len(sweeps), -1)
    step_of_sweep[nearest] = np.arange(num_samples)  # a sweep no step takes (none here: 10 Hz) is dropped
    sweep_of_row = np.searchsorted(sweeps, np.asarray(ann["timestamp_ns"], dtype=np.int64))
    steps = step_of_sweep[sweep_of_row]
    ex, ey, eh = sweep_pose[sweep_of_row].T
    x, y = ann["x"], ann["y"]
    city_x, city_y = ex + np.cos(eh) * x - np.sin(eh) * y, ey + np.sin(eh) * x + np.cos(eh) * y
    heading = eh + ann["yaw"]
    by_track: dict[str, list[int]] = {}
    for i, uuid in enumerate(ann["track_uuid"]):
        if steps[i] >= 0:
            by_track.setdefault(str(uuid), []).append(i)
    tracks = {}
    for uuid, idx in by_track.items():
        idx = np.array(idx)[np.argsort(steps[idx], kind="stable")]
        tracks[uuid] = {
            "category": str(ann["category"][idx[0]]),
            "length": float(ann["length_m"][idx[0]]),
            "width": float(ann["width_m"][idx[0]]),
            "step": steps[idx],
            "x": city_x[idx],
            "y": city_y[idx],
            "h": heading[idx],
        }
    rows, unknown = [], set()
    for uuid, tr in tracks.items():
        if tr["category"] not in TYPES:
            unknown.add(tr["category"])
        rows.append(
            {
                "id": uuid,
                "type": TYPES.get(tr["category"], AgentType.GENERIC_OBJECT),
                "length_m": tr["length"],
                "width_m": tr["width"],
                "step": tr["step"],
                "x": tr["x"],
                "y": tr["y"],
                "heading": (tr["h"] + np.pi) % (2 * np.pi) - np.pi,
                "speed": None,
            }
        )
    lanes, polygons = read_map(maps[0])
    notes = [
        "no traffic lights in the source: TLC is 1",
        "no speed limits in the source: 15 m/s",
        "ego size: the Argoverse 2 Ford Fusion Hybrid, 4.872 x 1.852 m (the source has none)",
    ]
    if unknown:
        notes.append(f"categories taken as generic objects: {', '.join(sorted(unknown))}")
    return RecordedLog(
        "av2-sensor",
        folder.name,
        "ego",
        np.arange(num_samples) * SIM_DT_S,
        ego_pose,
        np.ones(num_samples, dtype=bool),
        None,
        object_tracks(rows, num_samples),
        tuple(lanes),
        tuple(polygons),
        (),
        ARGO_FUSION,
        tuple(notes),
        (str(folder / "annotations.feather"), str(folder / "city_SE3_egovehicle.feather"), str(maps[0])),
    )
