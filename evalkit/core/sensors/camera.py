"""Pinhole cameras on the ego and the ray caster that renders them.

Frames: the world is z-up (metres); camera points are returned in the **ego frame** of the rendered pose: origin on
the ground under the rear axle, x forward, y left, z up. Each view gives RGB (H, W, 3) uint8, the exact 3-D point
hit by each pixel's ray (H, W, 3) float32 in that ego frame, and a validity mask (hit, 0.5 m <= depth <= 50 m).

Two engines give the same first hits: trimesh with embreex (``engine="embree"``, the default where embreex
imports) and an analytic numpy caster for the ground plane and oriented boxes (``engine="numpy"``), which needs
no compiled extension.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.scene import Scene
from evalkit.core.sensors.world import Boxes, GroundTexture, ground_texture, scene_boxes

MIN_DEPTH_M = 0.5
MAX_DEPTH_M = 50.0
CULL_DISTANCE_M = 100.0
"""The numpy caster skips boxes further than this from the camera (pixels beyond 50 m are invalid anyway)."""
SUN = np.array([0.4, 0.3, 0.87]) / np.linalg.norm([0.4, 0.3, 0.87])


@dataclass(frozen=True)
class CameraRig:
    """``len(yaws_rad)`` pinhole cameras at the box centre, ``height_m`` above ground, pitched down."""

    width: int = 64
    height: int = 32
    hfov_rad: float = float(np.deg2rad(90.0))
    yaws_rad: tuple[float, ...] = (0.0, float(np.pi / 2), float(np.pi), float(-np.pi / 2))
    """Front, left, back, right (counter-clockwise from the ego's heading)."""
    height_m: float = 1.5
    pitch_rad: float = float(np.deg2rad(-8.0))
    forward_offset_m: float = C.EGO_REAR_AXLE_TO_CENTER_M

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(f"cam{i}" for i in range(len(self.yaws_rad)))

    def focal_px(self) -> float:
        return float((self.width / 2) / np.tan(self.hfov_rad / 2))

    def extrinsics(self) -> tuple[np.ndarray, np.ndarray]:
        """Camera-to-ego rotations (V, 3, 3) and camera origins (V, 3) in the ego frame. The camera frame is
        x along the optical axis, y to the image's left, z to the image's top (a pixel's ray is (1, -u, -v))."""
        cp, sp = np.cos(self.pitch_rad), np.sin(self.pitch_rad)
        pitch = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
        rots = []
        for yaw in self.yaws_rad:
            c, s = np.cos(yaw), np.sin(yaw)
            rots.append(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]) @ pitch)
        origins = np.tile([self.forward_offset_m, 0.0, self.height_m], (len(self.yaws_rad), 1))
        return np.array(rots), origins

    def rays_ego(self) -> tuple[np.ndarray, np.ndarray]:
        """Ray origins (V, H, W, 3) and unit directions (V, H, W, 3) in the ego frame (x forward, y left, z up)."""
        f = self.focal_px()
        u = (np.arange(self.width) + 0.5 - self.width / 2) / f
        v = (np.arange(self.height) + 0.5 - self.height / 2) / f
        uu, vv = np.meshgrid(u, v)
        cam = np.stack([np.ones_like(uu), -uu, -vv], -1)  # forward, left (image right is -y), up (image down is -z)
        rots, origins = self.extrinsics()
        dirs = np.einsum("vij,hwj->vhwi", rots, cam)
        dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
        return np.broadcast_to(origins[:, None, None], dirs.shape).copy(), dirs


@dataclass(frozen=True)
class MultiViewFrame:
    rgb: np.ndarray
    """(V, H, W, 3) uint8."""
    points: np.ndarray
    """(V, H, W, 3) float32, ego frame of the rendered pose."""
    valid: np.ndarray
    """(V, H, W) bool."""
    depth: np.ndarray
    """(V, H, W) float32 ray depth [m], inf where nothing was hit."""


def _box_frames(boxes: Boxes):
    c, s = np.cos(boxes.heading), np.sin(boxes.heading)
    center = np.column_stack([boxes.center, boxes.bottom_z + boxes.size[:, 2] / 2])
    return center, c, s


def _cast_numpy(origins: np.ndarray, dirs: np.ndarray, boxes: Boxes):
    """First hits of rays (N, 3) against the ground z = 0 and oriented boxes (slab test in each box frame)."""
    n = len(origins)
    t_best = np.full(n, np.inf)
    hit_id = np.full(n, -1)  # -1 ground, -2 nothing, else box index
    normal = np.zeros((n, 3))
    down = dirs[:, 2] < -1e-12
    t_ground = np.where(down, -origins[:, 2] / np.where(down, dirs[:, 2], -1.0), np.inf)
    t_best = np.where(t_ground > 0, t_ground, np.inf)
    normal[:, 2] = 1.0
    hit_id[:] = np.where(np.isfinite(t_best), -1, -2)
    center, c, s = _box_frames(boxes)
    half = boxes.size / 2
    reach = CULL_DISTANCE_M + np.linalg.norm(boxes.size, axis=1)
    near = np.linalg.norm(center[:, :2] - origins[0, :2], axis=1) <= reach
    for b in np.flatnonzero(near):
        rel = origins - center[b]
        o = np.column_stack([c[b] * rel[:, 0] + s[b] * rel[:, 1], -s[b] * rel[:, 0] + c[b] * rel[:, 1], rel[:, 2]])
        d = np.column_stack([c[b] * dirs[:, 0] + s[b] * dirs[:, 1], -s[b] * dirs[:, 0] + c[b] * dirs[:, 1], dirs[:, 2]])
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / d
            t1, t2 = (-half[b] - o) * inv, (half[b] - o) * inv
        t1 = np.where(np.isnan(t1), -np.inf, t1)
        t2 = np.where(np.isnan(t2), np.inf, t2)
        t_near = np.minimum(t1, t2).max(axis=1)
        t_far = np.maximum(t1, t2).min(axis=1)
        hit = (t_near <= t_far) & (t_near > 1e-9) & (t_near < t_best)
        if not hit.any():
            continue
        t_best[hit] = t_near[hit]
        hit_id[hit] = b
        axis = np.argmax(np.minimum(t1, t2)[hit], axis=1)  # the slab entered last is the face hit
        local = np.zeros((int(hit.sum()), 3))
        local[np.arange(len(axis)), axis] = -np.sign(d[hit][np.arange(len(axis)), axis])
        normal[hit] = np.column_stack(
            [c[b] * local[:, 0] - s[b] * local[:, 1], s[b] * local[:, 0] + c[b] * local[:, 1], local[:, 2]]
        )
    return t_best, hit_id, normal


_UNIT_CORNERS = np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)])
_UNIT_FACES = np.array(
    [  # two outward-facing triangles per side of the unit cube above
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ]
)


def _box_mesh(boxes: Boxes):
    """All boxes and a large ground square as one trimesh (vertices built in numpy, not box by box)."""
    import trimesh

    center, c, s = _box_frames(boxes)
    local = _UNIT_CORNERS[None] * boxes.size[:, None, :]  # (B, 8, 3)
    verts = np.stack(
        [
            c[:, None] * local[..., 0] - s[:, None] * local[..., 1] + center[:, None, 0],
            s[:, None] * local[..., 0] + c[:, None] * local[..., 1] + center[:, None, 1],
            local[..., 2] + center[:, None, 2],
        ],
        -1,
    ).reshape(-1, 3)
    faces = (_UNIT_FACES[None] + 8 * np.arange(len(center))[:, None, None]).reshape(-1, 3)
    ground_v = np.array([[-1e4, -1e4, 0], [1e4, -1e4, 0], [1e4, 1e4, 0], [-1e4, 1e4, 0]], float)
    ground_f = np.array([[0, 1, 2], [0, 2, 3]]) + len(verts)
    mesh = trimesh.Trimesh(vertices=np.vstack([verts, ground_v]), faces=np.vstack([faces, ground_f]), process=False)
    owners = np.concatenate([np.repeat(np.arange(len(center)), 12), [-1, -1]])
    return mesh, owners


def _cast_embree(origins: np.ndarray, dirs: np.ndarray, boxes: Boxes):
    mesh, owners = _box_mesh(boxes)
    loc, ray_idx, tri_idx = mesh.ray.intersects_location(origins, dirs, multiple_hits=False)
    n = len(origins)
    t_best = np.full(n, np.inf)
    hit_id = np.full(n, -2)
    normal = np.zeros((n, 3))
    t_best[ray_idx] = np.einsum("ij,ij->i", loc - origins[ray_idx], dirs[ray_idx])
    hit_id[ray_idx] = owners[tri_idx]
    normal[ray_idx] = mesh.face_normals[tri_idx]
    return t_best, hit_id, normal


def default_engine() -> str:
    try:
        import embreex  # noqa: F401

        return "embree"
    except ImportError:
        return "numpy"


def render(
    rig: CameraRig, ego_pose: np.ndarray, boxes: Boxes, texture: GroundTexture, engine: str | None = None
) -> MultiViewFrame:
    """Render the rig mounted on the rear-axle pose ``ego_pose`` (world x, y, heading)."""
    origins_e, dirs_e = rig.rays_ego()
    shape = dirs_e.shape[:-1]
    c, s = np.cos(ego_pose[2]), np.sin(ego_pose[2])
    rot = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    origins = origins_e.reshape(-1, 3) @ rot.T + np.array([ego_pose[0], ego_pose[1], 0.0])
    dirs = dirs_e.reshape(-1, 3) @ rot.T
    engine = engine or default_engine()
    cast = _cast_embree if engine == "embree" else _cast_numpy
    t, hit_id, normal = cast(origins, dirs, boxes)
    hits = np.isfinite(t)
    world = origins + np.where(hits, t, 0.0)[:, None] * dirs
    rgb = np.zeros((len(t), 3), np.uint8)
    sky = ~hits
    rgb[sky] = (150, 190, 235)
    ground = hit_id == -1
    if ground.any():
        rgb[ground] = texture.lookup(world[ground, :2])
    objs = hit_id >= 0
    if objs.any():
        shade = 0.45 + 0.55 * np.clip(np.abs(normal[objs] @ SUN), 0, 1)
        rgb[objs] = np.clip(boxes.color[hit_id[objs]] * shade[:, None], 0, 255).astype(np.uint8)
    rel = world - np.array([ego_pose[0], ego_pose[1], 0.0])
    points = rel @ rot  # into the ego frame
    valid = hits & (t >= MIN_DEPTH_M) & (t <= MAX_DEPTH_M)
    return MultiViewFrame(
        rgb.reshape(shape + (3,)),
        points.reshape(shape + (3,)).astype(np.float32),
        valid.reshape(shape),
        np.where(hits, t, np.inf).reshape(shape).astype(np.float32),
    )


def render_scene_frame(
    scene: Scene,
    rig: CameraRig = CameraRig(),
    step: int = 0,
    engine: str | None = None,
    texture: GroundTexture | None = None,
    ego_pose: np.ndarray | None = None,
) -> MultiViewFrame:
    """The cameras of ``scene`` at ``step`` samples after t = 0 (negative: history, using the logged ego pose)."""
    if ego_pose is None:
        k = len(scene.ego.history_pose) - 1 + min(step, 0)
        ego_pose = scene.ego.history_pose[k]
    return render(rig, np.asarray(ego_pose, float), scene_boxes(scene, step), texture or ground_texture(scene), engine)


def history_steps(count: int) -> tuple[int, ...]:
    """Simulation steps (10 Hz, 0 = t = 0) of the last ``count`` 2 Hz history frames, oldest first."""
    return tuple(-5 * k for k in range(count - 1, -1, -1))


def render_frames(scene: Scene, steps: tuple[int, ...], rig: CameraRig = CameraRig()) -> tuple[MultiViewFrame, ...]:
    """The camera frames of ``scene`` at ``steps`` (the logged ego poses), sharing one ground texture."""
    texture = ground_texture(scene)
    return tuple(render_scene_frame(scene, rig, step, texture=texture) for step in steps)
