"""Training clips for GeoWAM from scenes: K = 3 history frames and F = 8 future frames at 2 Hz, rendered once.

For a scene at t = 0: frames at -1.0, -0.5, 0 s (the logged ego poses) and +0.5 ... +4.0 s (the logged expert
future), each rendered with the multiview rig from that frame's own ego pose, with the objects where the log has
them then. Targets: point maps in each frame's own ego frame, the expert future in the ego frame at t, and the
history relative poses; metric targets are scaled by 0.1 (DVGT's ``gt_scale_factor``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from evalkit.core.frames import absolute_to_relative_poses, relative_to_absolute_poses
from evalkit.core.scene import Scene
from evalkit.sensors.camera import CameraRig, render_scene_frame
from evalkit.sensors.world import ground_texture

SCALE = 0.1
CLIPS_VERSION = 2
"""Bump when :class:`Clip` changes: the cache file is named after it (``geowam-clips-v2.npz``)."""
HISTORY_STEPS = (-10, -5, 0)  # 10 Hz samples of the 2 Hz history frames
FUTURE_STEPS = tuple(5 * (k + 1) for k in range(8))


@dataclass(frozen=True)
class Clip:
    images: np.ndarray        # (K + F, V, H, W, 3) uint8
    points: np.ndarray        # (K + F, V, H, W, 3) float16, x0.1, each frame's own ego frame
    valid: np.ndarray         # (K + F, V, H, W) bool
    trajectory: np.ndarray    # (F, 3) float32: x, y [x0.1 m], yaw [rad] in the ego frame at t
    relative_pose: np.ndarray  # (K - 1, 3) float32: ego_{j-1} -> ego_j, x0.1 for x, y
    ego_status: np.ndarray     # (8,) float32: see ego_status_vector


def ego_status_vector(velocity: np.ndarray, acceleration: np.ndarray, command_one_hot: np.ndarray) -> np.ndarray:
    """GeoWAM's ego-status input (8,): velocity and acceleration at t in the ego body frame (longitudinal, lateral)
    [m/s, m/s^2] scaled by 0.1, then the one-hot driving command (left, straight, right, unknown)."""
    return np.concatenate([np.asarray(velocity, float) * SCALE, np.asarray(acceleration, float) * SCALE,
                           np.asarray(command_one_hot, float)]).astype(np.float32)


def scene_clip(scene: Scene, rig: CameraRig = CameraRig()) -> Clip:
    ego = scene.ego
    texture = ground_texture(scene)
    current = ego.current_pose
    history_poses = [ego.history_pose[len(ego.history_pose) - 1 + s] for s in HISTORY_STEPS]
    future_world = relative_to_absolute_poses(current, ego.future_poses)
    frames = [render_scene_frame(scene, rig, s, texture=texture, ego_pose=p) for s, p in zip(HISTORY_STEPS, history_poses)]
    frames += [render_scene_frame(scene, rig, s, texture=texture, ego_pose=p) for s, p in zip(FUTURE_STEPS, future_world)]
    rel = [absolute_to_relative_poses(history_poses[j - 1], history_poses[j][None])[0] for j in range(1, len(history_poses))]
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
        ego_status=ego_status_vector(ego.history_velocity[-1], ego.history_acceleration[-1], ego.driving_command.one_hot),
    )


def build_dataset(scene_paths: list[Path], cache: Path | None = None, rig: CameraRig = CameraRig(), progress=None) -> dict[str, np.ndarray]:
    """Stacked clips of every scene (arrays with a leading N), cached as one NPZ (no pickle) when ``cache`` is set."""
    from scenarios.schema import load_scene

    if cache is not None and Path(cache).is_file():
        with np.load(cache, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    clips = []
    for i, path in enumerate(scene_paths):
        clips.append(scene_clip(load_scene(path), rig))
        if progress:
            progress(i + 1, len(scene_paths))
    data = {name: np.stack([getattr(c, name) for c in clips]) for name in Clip.__dataclass_fields__}
    if cache is not None:
        Path(cache).parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(cache).with_name(Path(cache).name + ".tmp.npz")
        np.savez(tmp, **data)
        tmp.replace(cache)
    return data
