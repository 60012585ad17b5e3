"""Vectorised 2-D geometry for the scorer (no shapely). World frame, metres.

Boundary semantics follow NAVSIM (``shared/specs/epdms.md`` §10.14): point-in-polygon tests treat a point *on* a
boundary as outside; box-vs-box, segment-vs-box and box-vs-polygon tests use "intersects", where touching counts.
"""

from __future__ import annotations

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import box_corners, boxes_intersect
from evalkit.core.types import StateIndex as S

BOUNDARY_EPS_M = 1e-9

__all__ = ["box_corners", "box_hits", "boxes_intersect", "ego_coords", "points_in_ring", "segments_intersect_boxes", "boxes_intersect_ring"]


def ego_coords(states: np.ndarray) -> np.ndarray:
    """(..., 5, 2): the ego box corners FL, RL, RR, FR and the centre, from rear-axle states (..., 11)."""
    heading = states[..., S.HEADING]
    c, s = np.cos(heading), np.sin(heading)
    cx = states[..., S.X] + C.EGO_REAR_AXLE_TO_CENTER_M * c
    cy = states[..., S.Y] + C.EGO_REAR_AXLE_TO_CENTER_M * s
    hl, hw = C.EGO_HALF_LENGTH_M, C.EGO_HALF_WIDTH_M
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [0, 0]], dtype=np.float64)
    dx, dy = signs[:, 0] * hl, signs[:, 1] * hw
    x = cx[..., None] + c[..., None] * dx - s[..., None] * dy
    y = cy[..., None] + s[..., None] * dx + c[..., None] * dy
    return np.stack([x, y], axis=-1)


def box_hits(corners_a: np.ndarray, corners_b: np.ndarray) -> np.ndarray:
    """:func:`boxes_intersect` over broadcast quads (..., 4, 2), running the separating-axis test only on pairs
    whose bounding circles overlap (most pairs in a scene are far apart). Centres and radii are taken before
    broadcasting, so far pairs cost a 2-vector distance each."""
    ca, cb = corners_a.mean(axis=-2), corners_b.mean(axis=-2)
    ra = np.max(np.linalg.norm(corners_a - ca[..., None, :], axis=-1), axis=-1)
    rb = np.max(np.linalg.norm(corners_b - cb[..., None, :], axis=-1), axis=-1)
    near = np.linalg.norm(ca - cb, axis=-1) <= ra + rb + 1e-9
    hits = np.zeros(near.shape, dtype=bool)
    if near.any():
        idx = np.nonzero(near)
        a = np.broadcast_to(corners_a, near.shape + (4, 2))[idx]
        b = np.broadcast_to(corners_b, near.shape + (4, 2))[idx]
        hits[idx] = boxes_intersect(a, b)
    return hits


def points_in_ring(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Strict interior test of points (..., 2) in a simple ring (R, 2): on the boundary counts as outside."""
    shape = points.shape[:-1]
    pts = points.reshape(-1, 2)
    lo, hi = ring.min(axis=0), ring.max(axis=0)
    candidate = np.all((pts > lo) & (pts < hi), axis=1)  # strictly inside the bounding box, else outside
    result = np.zeros(len(pts), dtype=bool)
    if candidate.any():
        result[candidate] = _points_in_ring_exact(pts[candidate], ring)
    return result.reshape(shape)


def _points_in_ring_exact(pts: np.ndarray, ring: np.ndarray) -> np.ndarray:
    px, py = pts[:, 0:1], pts[:, 1:2]
    x0, y0 = ring[None, :, 0], ring[None, :, 1]
    x1, y1 = np.roll(ring[:, 0], -1)[None], np.roll(ring[:, 1], -1)[None]
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    inside = np.sum(crosses & (px < x_at), axis=1) % 2 == 1
    # on an edge: collinear with it and within its extent
    ex, ey = x1 - x0, y1 - y0
    cross = ex * (py - y0) - ey * (px - x0)
    length = np.hypot(ex, ey)
    dot = (px - x0) * ex + (py - y0) * ey
    on_edge = (np.abs(cross) <= BOUNDARY_EPS_M * np.maximum(length, 1.0)) & (dot >= -BOUNDARY_EPS_M) & (dot <= length**2 + BOUNDARY_EPS_M)
    return inside & ~np.any(on_edge, axis=1)


def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


def _segments_touch(p0, p1, q0, q1) -> np.ndarray:
    """Whether segments p0-p1 and q0-q1 (..., 2) intersect, touching included."""
    o1 = _orient(p0[..., 0], p0[..., 1], p1[..., 0], p1[..., 1], q0[..., 0], q0[..., 1])
    o2 = _orient(p0[..., 0], p0[..., 1], p1[..., 0], p1[..., 1], q1[..., 0], q1[..., 1])
    o3 = _orient(q0[..., 0], q0[..., 1], q1[..., 0], q1[..., 1], p0[..., 0], p0[..., 1])
    o4 = _orient(q0[..., 0], q0[..., 1], q1[..., 0], q1[..., 1], p1[..., 0], p1[..., 1])
    proper = (o1 * o2 <= 0) & (o3 * o4 <= 0)
    # collinear segments need overlapping extents
    collinear = (o1 == 0) & (o2 == 0) & (o3 == 0) & (o4 == 0)  # all four: a degenerate segment is a point
    overlap = (np.maximum(np.minimum(p0[..., 0], p1[..., 0]), np.minimum(q0[..., 0], q1[..., 0]))
               <= np.minimum(np.maximum(p0[..., 0], p1[..., 0]), np.maximum(q0[..., 0], q1[..., 0]))) & (
        np.maximum(np.minimum(p0[..., 1], p1[..., 1]), np.minimum(q0[..., 1], q1[..., 1]))
        <= np.minimum(np.maximum(p0[..., 1], p1[..., 1]), np.maximum(q0[..., 1], q1[..., 1])))
    return np.where(collinear, overlap, proper)


def _in_convex_closed(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Points (..., 2) inside or on convex quads (..., 4, 2) given counter-clockwise or clockwise."""
    nxt = np.roll(corners, -1, axis=-2)
    cross = (nxt[..., 0] - corners[..., 0]) * (points[..., None, 1] - corners[..., 1]) - (
        nxt[..., 1] - corners[..., 1]) * (points[..., None, 0] - corners[..., 0])
    return np.all(cross >= 0, axis=-1) | np.all(cross <= 0, axis=-1)


def segments_intersect_boxes(p0: np.ndarray, p1: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Segment p0-p1 (..., 2) vs box (..., 4, 2), touching counts: an endpoint inside, or an edge crossed."""
    hit = _in_convex_closed(p0, corners) | _in_convex_closed(p1, corners)
    nxt = np.roll(corners, -1, axis=-2)
    for k in range(4):
        hit |= _segments_touch(p0, p1, corners[..., k, :], nxt[..., k, :])
    return hit


def boxes_intersect_ring(corners: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Boxes (..., 4, 2) vs a simple polygon ring (R, 2), touching counts."""
    shape = corners.shape[:-2]
    boxes = corners.reshape(-1, 4, 2)
    ring_in_box = _in_convex_closed(ring[None, :, :], boxes[:, None, :, :]).any(axis=1)
    from evalkit.core.geometry import points_in_polygon

    box_in_ring = points_in_polygon(boxes.reshape(-1, 2), ring).reshape(-1, 4).any(axis=1)
    b0, b1 = boxes, np.roll(boxes, -1, axis=1)
    r0, r1 = ring, np.roll(ring, -1, axis=0)
    edges = _segments_touch(b0[:, :, None, :], b1[:, :, None, :], r0[None, None], r1[None, None]).any(axis=(1, 2))
    return (ring_in_box | box_in_ring | edges).reshape(shape)
