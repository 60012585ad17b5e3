"""What the cameras see, in the world frame (z up, metres): a textured ground and boxes.

The ground's colour comes from a bird's-eye texture rasterised once per map (road vs. off-road, lane edges in
white, a 2 m checker so ego motion is observable from images); objects are boxes with a height per class,
shaded by their face normal; traffic-light heads are small boxes above each governed connector's entry, coloured
by their state.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np

from evalkit.core.geometry import points_in_polygon_grid
from evalkit.core.scene import AGENT_T0_INDEX, DRIVABLE_KINDS, Scene
from evalkit.core.types import AgentType, TrafficLightState

TEXTURE_RESOLUTION_M = 0.25
TEXTURE_HALF_EXTENT_M = 50.0
MARKING_HALF_WIDTH_M = 0.12
HEIGHT_M = {
    AgentType.VEHICLE: 1.6,
    AgentType.PEDESTRIAN: 1.75,
    AgentType.BICYCLE: 1.5,
    AgentType.TRAFFIC_CONE: 0.7,
    AgentType.BARRIER: 1.0,
    AgentType.CZONE_SIGN: 1.2,
    AgentType.GENERIC_OBJECT: 0.8,
}
BASE_COLOR = {
    AgentType.VEHICLE: (40, 90, 200),
    AgentType.PEDESTRIAN: (230, 140, 40),
    AgentType.BICYCLE: (200, 60, 160),
    AgentType.TRAFFIC_CONE: (255, 110, 0),
    AgentType.BARRIER: (235, 235, 60),
    AgentType.CZONE_SIGN: (250, 200, 0),
    AgentType.GENERIC_OBJECT: (150, 110, 80),
}
LIGHT_COLOR = {
    TrafficLightState.GREEN: (0, 230, 60),
    TrafficLightState.YELLOW: (255, 200, 0),
    TrafficLightState.RED: (240, 20, 20),
    TrafficLightState.UNKNOWN: (120, 120, 120),
}
LIGHT_HEAD_SIZE_M = (0.6, 0.6, 1.0)
LIGHT_HEAD_BASE_M = 2.5


@dataclass(frozen=True)
class Boxes:
    """(B,) oriented boxes standing on the ground: centre (x, y) [m], heading [rad], length, width, height [m],
    RGB base colour (B, 3) uint8, and an elevation of the box bottom [m] (light heads float)."""

    center: np.ndarray
    heading: np.ndarray
    size: np.ndarray
    color: np.ndarray
    bottom_z: np.ndarray

    @staticmethod
    def empty() -> Boxes:
        return Boxes(np.zeros((0, 2)), np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3), np.uint8), np.zeros(0))


@dataclass(frozen=True)
class GroundTexture:
    """RGB (H, W, 3) over a square around ``origin`` (world x, y of pixel [0, 0]'s corner), ``resolution`` m/px."""

    rgb: np.ndarray
    origin: np.ndarray
    resolution: float

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        ij = np.floor((xy - self.origin) / self.resolution).astype(np.int64)
        h, w = self.rgb.shape[:2]
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < w) & (ij[:, 1] >= 0) & (ij[:, 1] < h)
        out = np.empty((len(xy), 3), np.uint8)
        out[inside] = self.rgb[ij[inside, 1], ij[inside, 0]]
        checker = ((np.floor(xy[~inside, 0] / 2.0) + np.floor(xy[~inside, 1] / 2.0)) % 2).astype(np.uint8)
        out[~inside] = np.stack([70 + 12 * checker, 110 + 12 * checker, 60 + 10 * checker], -1)
        return out


def ground_texture(scene: Scene) -> GroundTexture:
    """Rasterise the scene's map around its ego (once per scene)."""
    center = scene.ego.current_pose[:2]
    n = int(2 * TEXTURE_HALF_EXTENT_M / TEXTURE_RESOLUTION_M)
    origin = center - TEXTURE_HALF_EXTENT_M
    cells = (np.arange(n) + 0.5) * TEXTURE_RESOLUTION_M
    xs, ys = origin[0] + cells, origin[1] + cells
    gx, gy = np.meshgrid(xs, ys)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    road = np.zeros((n, n), bool)  # [row (y), column (x)]
    for pg in scene.map.polygons:
        if pg.kind in DRIVABLE_KINDS:
            lo, hi = pg.ring.min(axis=0), pg.ring.max(axis=0)
            cols = np.flatnonzero((xs >= lo[0]) & (xs <= hi[0]))
            rows = np.flatnonzero((ys >= lo[1]) & (ys <= hi[1]))
            if len(cols) and len(rows):  # the grid points in the ring's bounding box: one block, filled by scanlines
                c, r = slice(cols[0], cols[-1] + 1), slice(rows[0], rows[-1] + 1)
                road[r, c] |= points_in_polygon_grid(xs[c], ys[r], pg.ring)
    road = road.ravel()
    checker = ((np.floor(pts[:, 0] / 2.0) + np.floor(pts[:, 1] / 2.0)) % 2).astype(np.uint8)
    rgb = np.where(
        road[:, None],
        np.stack([60 + 10 * checker] * 3, -1),
        np.stack([70 + 12 * checker, 110 + 12 * checker, 60 + 10 * checker], -1),
    )
    rgb = rgb.reshape(n, n, 3).astype(np.uint8)
    # lane edges: both boundaries of every non-connector lane, sampled densely and stamped in one go
    stamps = []
    offsets = np.arange(-MARKING_HALF_WIDTH_M, MARKING_HALF_WIDTH_M + 1e-9, TEXTURE_RESOLUTION_M / 2)
    for lane in scene.map.lanes:
        if lane.is_connector:
            continue
        a, seg = lane.centerline[:-1], np.diff(lane.centerline, axis=0)
        length = np.linalg.norm(seg, axis=1)
        ok = length > 1e-6
        a, seg, length = a[ok], seg[ok], length[ok]
        counts = np.ceil(length / (TEXTURE_RESOLUTION_M / 2)).astype(int)
        which = np.repeat(np.arange(len(a)), counts)
        t = (np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)) * (TEXTURE_RESOLUTION_M / 2)
        base = a[which] + seg[which] * (t / length[which])[:, None]
        normal = np.column_stack([-seg[which, 1], seg[which, 0]]) / length[which][:, None]
        for side in (-1.0, 1.0):
            for off in offsets:
                stamps.append(base + normal * (side * lane.width_m / 2 + off))
    if stamps:
        ij = np.floor((np.vstack(stamps) - origin) / TEXTURE_RESOLUTION_M).astype(np.int64)
        ok = (ij >= 0).all(axis=1) & (ij < n).all(axis=1)
        rgb[ij[ok, 1], ij[ok, 0]] = (235, 235, 235)
    return GroundTexture(rgb, origin, TEXTURE_RESOLUTION_M)


def scene_boxes(scene: Scene, step: int = 0) -> Boxes:
    """Objects and traffic-light heads at ``step`` samples after t = 0 (negative for the history, 10 Hz)."""
    ag = scene.agents
    k = AGENT_T0_INDEX + step
    live = ag.valid[:, k] if ag.num_agents else np.zeros(0, bool)
    idx = np.flatnonzero(live)
    centers = np.column_stack([ag.x[idx, k], ag.y[idx, k]]) if len(idx) else np.zeros((0, 2))
    sizes = np.array([[ag.length_m[i], ag.width_m[i], HEIGHT_M[ag.types[i]]] for i in idx]).reshape(-1, 3)
    colors = []
    for i in idx:
        base = np.array(BASE_COLOR[ag.types[i]], float)
        jitter = (zlib.crc32(ag.ids[i].encode()) % 7 - 3) * 8.0  # per-object variation, stable across processes
        colors.append(np.clip(base + jitter, 0, 255))
    heads_c, heads_h, heads_col = [], [], []
    for light in scene.traffic_lights:
        state = light.state_at_step(step)
        line = scene.map.lane(light.lane_ids[0]).centerline  # one head per light, at its stop line
        d = line[1] - line[0]
        h = float(np.arctan2(d[1], d[0]))
        heads_c.append(line[0] + np.array([-np.sin(h), np.cos(h)]) * -2.5)  # to the right of the lane
        heads_h.append(h)
        heads_col.append(LIGHT_COLOR[state])
    n_heads = len(heads_c)
    return Boxes(
        center=np.vstack([centers] + ([np.array(heads_c)] if n_heads else [])),
        heading=np.concatenate([ag.heading[idx, k] if len(idx) else np.zeros(0), np.array(heads_h)]),
        size=np.vstack([sizes] + ([np.tile(LIGHT_HEAD_SIZE_M, (n_heads, 1))] if n_heads else [])),
        color=np.vstack([np.array(colors).reshape(-1, 3)] + ([np.array(heads_col, float)] if n_heads else [])).astype(
            np.uint8
        ),
        bottom_z=np.concatenate([np.zeros(len(idx)), np.full(n_heads, LIGHT_HEAD_BASE_M)]),
    )
