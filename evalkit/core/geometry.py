"""Small vectorised 2-D geometry shared by the world simulation (no shapely). Units: metres, radians."""

from __future__ import annotations

import numpy as np


def box_corners(x, y, heading, length, width) -> np.ndarray:
    """Corners (..., 4, 2) of oriented boxes centred at (x, y): front-left, rear-left, rear-right, front-right."""
    x, y, heading, length, width = np.broadcast_arrays(*(np.asarray(a, dtype=np.float64) for a in (x, y, heading, length, width)))
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = length / 2.0, width / 2.0
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    dx = signs[:, 0] * hl[..., None]
    dy = signs[:, 1] * hw[..., None]
    return np.stack([x[..., None] + c[..., None] * dx - s[..., None] * dy, y[..., None] + s[..., None] * dx + c[..., None] * dy], -1)


def boxes_intersect(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """Separating-axis test for convex quads (..., 4, 2) broadcast against each other; touching counts as intersecting."""
    a, b = np.broadcast_arrays(corners_a, corners_b)
    hit = np.ones(a.shape[:-2], dtype=bool)
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=-2) - poly
        normals = np.stack([-edges[..., 1], edges[..., 0]], axis=-1)
        for k in range(4):
            axis = normals[..., k, :][..., None, :]
            pa = np.sum(a * axis, axis=-1)
            pb = np.sum(b * axis, axis=-1)
            separated = (pa.max(-1) < pb.min(-1)) | (pb.max(-1) < pa.min(-1))
            hit &= ~separated
    return hit


def oriented_boxes_overlap(ca, ha, la, wa, cb, hb, lb, wb) -> np.ndarray:
    """Separating-axis test of oriented rectangles given by centre (..., 2), heading, length and width (broadcast);
    touching counts as overlapping. The same test as :func:`boxes_intersect` without building corners."""
    d = np.asarray(cb, dtype=np.float64) - np.asarray(ca, dtype=np.float64)
    ua = np.stack([np.cos(ha), np.sin(ha)], -1)
    va = np.stack([-np.sin(ha), np.cos(ha)], -1)
    ub = np.stack([np.cos(hb), np.sin(hb)], -1)
    vb = np.stack([-np.sin(hb), np.cos(hb)], -1)
    dot = lambda p, q: np.sum(p * q, axis=-1)
    overlap = np.ones(np.broadcast_shapes(d.shape[:-1], np.shape(ha), np.shape(hb)), dtype=bool)
    for axis in (ua, va, ub, vb):
        ra = la / 2 * np.abs(dot(axis, ua)) + wa / 2 * np.abs(dot(axis, va))
        rb = lb / 2 * np.abs(dot(axis, ub)) + wb / 2 * np.abs(dot(axis, vb))
        overlap &= np.abs(dot(d, axis)) <= ra + rb
    return overlap


def point_polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from points (M, 2) to a polyline (P, 2)."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=1), 1e-12)
    t = np.clip(np.einsum("mpk,pk->mp", points[:, None, :] - a[None], ab) / denom, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=-1), axis=1)


def polyline_arclength(polyline: np.ndarray) -> np.ndarray:
    """Cumulative arc length [m] at each vertex of a polyline (P, 2)."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def project_to_polyline(points: np.ndarray, polyline: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Arc length s [m] of the closest point on the polyline and the signed lateral offset [m] (left positive)."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    a, b = polyline[:-1], polyline[1:]
    ab = b - a
    seg_len = np.maximum(np.linalg.norm(ab, axis=1), 1e-12)
    t = np.clip(np.einsum("mpk,pk->mp", points[:, None, :] - a[None], ab) / seg_len**2, 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    dist = np.linalg.norm(points[:, None, :] - closest, axis=-1)
    best = np.argmin(dist, axis=1)
    rows = np.arange(len(points))
    s = polyline_arclength(polyline)[best] + t[rows, best] * seg_len[best]
    rel = points - closest[rows, best]
    cross = ab[best, 0] * rel[:, 1] - ab[best, 1] * rel[:, 0]
    return s, np.sign(cross) * dist[rows, best]


def interpolate_polyline(polyline: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (M, 2) and tangent headings (M,) [rad] at arc lengths s; beyond the ends it extrapolates linearly."""
    cum = polyline_arclength(polyline)
    s = np.asarray(s, dtype=np.float64)
    idx = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(polyline) - 2)
    seg = polyline[idx + 1] - polyline[idx]
    seg_len = np.maximum(np.linalg.norm(seg, axis=-1), 1e-12)
    frac = (s - cum[idx]) / seg_len
    pts = polyline[idx] + frac[..., None] * seg
    return pts, np.arctan2(seg[..., 1], seg[..., 0])


def points_in_polygon(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Even-odd test of points (M, 2) against a simple ring (P, 2); points on the boundary may go either way."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    x, y = points[:, 0:1], points[:, 1:2]
    x0, y0 = ring[:, 0][None], ring[:, 1][None]
    x1, y1 = np.roll(ring[:, 0], -1)[None], np.roll(ring[:, 1], -1)[None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.sum(crosses & (x < x_at), axis=1) % 2 == 1


def lane_polygon(centerline: np.ndarray, width_m: float) -> np.ndarray:
    """A lane's ring (2P, 2) from its centreline and width: the left edge forward, the right edge backward."""
    d = np.gradient(centerline, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], axis=-1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    left = centerline + n * width_m / 2.0
    right = centerline - n * width_m / 2.0
    return np.vstack([left, right[::-1]])
