"""A disk cache of rendered camera frames, so runs that see the same scenes through the same rig render them once.

The sweep points every cell at one cache: cells that differ only in agent parameters, traffic, metric options or
seeds plan from the same logged frames. A frame depends on the scene file, the rig, the history steps and the
renderer, and its key holds all four (the scene by the SHA-256 of its JSON and array files, so a regenerated split never reads
stale frames). Entries are written atomically; two workers rendering the same scene write the same bytes.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from evalkit.core.files import atomic_write
from evalkit.core.sensors.camera import CameraRig, MultiViewFrame

FRAME_CACHE_VERSION = 1
"""Bump when the renderer changes what it draws."""

FIELDS = ("rgb", "points", "valid", "depth")


class FrameCache:
    def __init__(self, root: Path, rig: CameraRig):
        self.root = Path(root)
        self.rig_key = hashlib.sha256(
            json.dumps([FRAME_CACHE_VERSION, asdict(rig)], sort_keys=True).encode()
        ).hexdigest()[:12]

    def _paths(self, scene_file: Path, steps: tuple[int, ...]) -> list[Path]:
        """One entry per step; the scene's files are hashed once for all of them."""
        scene_file = Path(scene_file)
        h = hashlib.sha256(scene_file.read_bytes())
        arrays = scene_file.with_suffix(".npz")  # a scene is its JSON and, beside it, its arrays
        if arrays.is_file():
            h.update(arrays.read_bytes())
        prefix = f"{scene_file.stem}-{h.hexdigest()[:16]}-{self.rig_key}"
        return [self.root / f"{prefix}-{step}.npz" for step in steps]

    def get(self, scene_file: Path, steps: tuple[int, ...]) -> tuple[MultiViewFrame, ...] | None:
        """The frames at ``steps`` (samples from t = 0) of the scene in ``scene_file``, or None if any is missing.
        One entry per step, so an agent that sees fewer history frames reuses another's."""
        paths = self._paths(scene_file, steps)
        if not all(p.is_file() for p in paths):
            return None
        frames = []
        for path in paths:
            with np.load(path) as data:
                frames.append(MultiViewFrame(**{f: data[f] for f in FIELDS}))
        return tuple(frames)

    def put(self, scene_file: Path, steps: tuple[int, ...], frames: tuple[MultiViewFrame, ...]) -> None:
        for path, frame in zip(self._paths(scene_file, steps), frames):
            buf = io.BytesIO()
            np.savez(buf, **{f: getattr(frame, f) for f in FIELDS})
            atomic_write(path, buf.getvalue())
