"""Rendering GeoWAM's training and evaluation clips from scenes, once, into a cached NPZ (the layout of
:class:`evalkit.agents.geowam.data.Clip`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from evalkit.agents.geowam.augment import with_moving_objects
from evalkit.agents.geowam.data import FUTURE_STEPS, HISTORY_STEPS, SCALE, Clip, ego_status_vector
from evalkit.core.frames import absolute_to_relative_poses, relative_to_absolute_poses
from evalkit.core.scene import Scene
from evalkit.core.sensors.camera import CameraRig, render_scene_frame
from evalkit.core.sensors.world import ground_texture


def scene_clip(scene: Scene, rig: CameraRig | None = None) -> Clip:
    rig = rig or CameraRig()
    ego = scene.ego
    texture = ground_texture(scene)
    current = ego.current_pose
    history_poses = [ego.history_pose[len(ego.history_pose) - 1 + s] for s in HISTORY_STEPS]
    future_world = relative_to_absolute_poses(current, ego.future_poses)
    frames = [
        render_scene_frame(scene, rig, s, texture=texture, ego_pose=p) for s, p in zip(HISTORY_STEPS, history_poses)
    ]
    frames += [
        render_scene_frame(scene, rig, s, texture=texture, ego_pose=p) for s, p in zip(FUTURE_STEPS, future_world)
    ]
    rel = [
        absolute_to_relative_poses(history_poses[j - 1], history_poses[j][None])[0]
        for j in range(1, len(history_poses))
    ]
    traj = ego.future_poses.astype(np.float32).copy()
    traj[:, :2] *= SCALE
    rel = np.array(rel, dtype=np.float32)
    rel[:, :2] *= SCALE
    return Clip(
        images=np.stack([f.rgb for f in frames]),
        points=(np.stack([f.points for f in frames]) * SCALE).astype(np.float16),
        valid=np.stack([f.valid for f in frames]),
        trajectory=traj,
        relative_pose=rel,
        ego_status=ego_status_vector(
            ego.history_velocity[-1], ego.history_acceleration[-1], ego.driving_command.one_hot
        ),
    )


def _clip_job(job) -> Clip:
    path, load_scene, rig, moving_objects = job
    scene = load_scene(path)
    return scene_clip(with_moving_objects(scene) if moving_objects else scene, rig)


def build_dataset(
    scene_paths: list[Path],
    load_scene: Callable[[Path], Scene],
    cache: Path | None = None,
    rig: CameraRig | None = None,
    progress=None,
    moving_objects: bool = False,
    workers: int = 1,
) -> dict[str, np.ndarray]:
    """Stacked clips of every scene (arrays with a leading N), cached as one NPZ (no pickle) when ``cache`` is set.
    ``load_scene`` reads a scene file (``evalkit.scenarios.schema.load_scene``; the agents layer does not import it);
    ``moving_objects`` adds moving vehicles to scenes with few (:mod:`evalkit.agents.geowam.augment`; training clips);
    ``workers`` processes render side by side."""
    if cache is not None and Path(cache).is_file():
        with np.load(cache, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    jobs = [(path, load_scene, rig, moving_objects) for path in scene_paths]
    clips = []
    if workers > 1 and len(jobs) > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(max_workers=workers) as pool:  # map keeps the order: the same file either way
            for clip in pool.map(_clip_job, jobs, chunksize=8):
                clips.append(clip)
                if progress:
                    progress(len(clips), len(jobs))
    else:
        for job in jobs:
            clips.append(_clip_job(job))
            if progress:
                progress(len(clips), len(jobs))
    data = {name: np.stack([getattr(c, name) for c in clips]) for name in Clip.__dataclass_fields__}
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(cache).with_name(f"{Path(cache).name}.tmp{os.getpid()}.npz")  # trainings side by side may both write
        np.savez(tmp, **data)
        tmp.replace(cache)
    return data
