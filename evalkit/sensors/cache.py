"""A disk cache of rendered camera frames, so runs that see the same scenes through the same rig render them once.

The sweep points every cell at one cache: cells that differ only in agent parameters, traffic, metric options or
seeds plan from the same logged frames. A frame depends on the scene file, the rig, the history steps and the
renderer, and its key holds all four (the scene file by the SHA-256 of its bytes, so a regenerated split never reads
stale frames). Entries are written atomically; two workers rendering the same scene write the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from dataclasses import asdict
from pathlib import Path

import numpy as np

from evalkit.sensors.camera import CameraRig, MultiViewFrame

FRAME_CACHE_VERSION = 1
"""Bump when the renderer changes what it draws."""

FIELDS = ("rgb", "points", "valid", "depth")


class FrameCache:
    def __init__(self, root: Path, rig: CameraRig):
        self.root = Path(root)
        self.rig_key = hashlib.sha256(json.dumps([FRAME_CACHE_VERSION, asdict(rig)], sort_keys=True).encode()).hexdigest()[:12]
        self.hits = self.misses = 0

    def _path(self, scene_file: Path, steps: tuple[int, ...]) -> Path:
        digest = hashlib.sha256(Path(scene_file).read_bytes()).hexdigest()[:16]
        return self.root / f"{Path(scene_file).stem}-{digest}-{self.rig_key}-{'_'.join(map(str, steps))}.npz"

    def get(self, scene_file: Path, steps: tuple[int, ...]) -> tuple[MultiViewFrame, ...] | None:
        path = self._path(scene_file, steps)
        if not path.is_file():
            self.misses += 1
            return None
        with np.load(path) as data:
            frames = tuple(MultiViewFrame(**{f: data[f][k] for f in FIELDS}) for k in range(len(steps)))
        self.hits += 1
        return frames

    def put(self, scene_file: Path, steps: tuple[int, ...], frames: tuple[MultiViewFrame, ...]) -> None:
        path = self._path(scene_file, steps)
        path.parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez(buf, **{f: np.stack([getattr(fr, f) for fr in frames]) for f in FIELDS})
        tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
        tmp.write_bytes(buf.getvalue())
        os.replace(tmp, path)
