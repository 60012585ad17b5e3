"""A recorded log kept beside its imported split, so a closed-loop drive can use the log as its world: the whole
map, every object's track, the lights and the logged driver over the log's length, at 10 Hz in the evalkit world
frame (metres, radians).

On disk: ``worlds/NAME.json`` (format, source, log and ego ids, the map's structure, the objects' ids and types, the
lights) + ``worlds/NAME.npz`` (the map's points and the tracks' arrays), written deterministically; the scenes cut
from the log name it in ``extras["world"]``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from evalkit.core.files import atomic_write
from evalkit.core.highway.export import WorldTracks
from evalkit.core.scene import SceneMap
from evalkit.core.types import AgentType
from evalkit.scenarios.recorded.frames import world_name, world_tracks
from evalkit.scenarios.recorded.log import RecordedLog
from evalkit.scenarios.schema import (
    SceneFormatError,
    map_from_records,
    map_to_records,
    npz_arrays,
    npz_bytes,
)
from evalkit.scenarios.worlds import ARRAYS  # the tracks' arrays, as the world cache stores them

FORMAT = "evalkit.recorded-world"
FORMAT_VERSION = 1
DIRECTORY = "worlds"


def save_world(log: RecordedLog, split_dir: Path) -> Path:
    """Write ``log`` as ``split_dir/worlds/NAME.json`` + ``.npz``; returns the JSON path."""
    tracks = world_tracks(log)
    map_doc, map_arrays = map_to_records(SceneMap(tuple(log.lanes), tuple(log.polygons), ()))
    name = world_name(log)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "source": log.source,
        "log_id": log.log_id,
        "ego_id": log.ego_id,
        "map": map_doc,
        "ids": list(tracks.ids),
        "types": [t.value for t in tracks.types],
        "light_ids": list(tracks.light_ids),
        "light_lane_ids": [list(lanes) for lanes in tracks.light_lane_ids],
    }
    arrays = {
        **map_arrays,
        **{f"tracks.{k}": np.asarray(getattr(tracks, k)) for k in ARRAYS},
        "ego_valid": np.asarray(log.ego_valid, dtype=bool),
    }
    out = Path(split_dir) / DIRECTORY
    out.mkdir(parents=True, exist_ok=True)
    atomic_write(out / f"{name}.npz", npz_bytes(arrays))
    atomic_write(out / f"{name}.json", (json.dumps(doc, indent=1, allow_nan=False) + "\n").encode())
    return out / f"{name}.json"


def load_world(path: Path) -> tuple[WorldTracks, np.ndarray, SceneMap, dict]:
    """The tracks, where the ego is observed (T,), the whole map (no route) and the JSON document of a world
    :func:`save_world` wrote; a missing or damaged file is a :class:`~evalkit.scenarios.schema.SceneFormatError`
    naming it."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        arrays = npz_arrays(path.with_suffix(".npz"))
    except (OSError, ValueError) as exc:
        raise SceneFormatError(path, "<file>", f"{type(exc).__name__}: {exc}", "a recorded world file") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT or doc.get("format_version") != FORMAT_VERSION:
        raise SceneFormatError(path, "format", str(doc.get("format"))[:80], f"{FORMAT!r} version {FORMAT_VERSION}")
    try:
        tracks = WorldTracks(
            ids=tuple(doc["ids"]),
            types=tuple(AgentType(t) for t in doc["types"]),
            light_ids=tuple(doc["light_ids"]),
            light_lane_ids=tuple(tuple(lanes) for lanes in doc["light_lane_ids"]),
            **{k: arrays[f"tracks.{k}"] for k in ARRAYS},
        )
        ego_valid = np.asarray(arrays["ego_valid"], dtype=bool).reshape(len(tracks.times_s))
    except (KeyError, TypeError, ValueError) as exc:
        raise SceneFormatError(path, "tracks", f"{type(exc).__name__}: {exc}", "the tracks save_world wrote") from None
    return tracks, ego_valid, map_from_records(path, doc.get("map"), arrays), doc
