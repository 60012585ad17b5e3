"""Vectorised 2-D geometry for the scorer (no shapely). World frame, metres.

Boundary semantics follow NAVSIM (``docs/spec.md`` §10.14): point-in-polygon tests treat a point *on* a
boundary as outside; box-vs-box, segment-vs-box and box-vs-polygon tests use "intersects", where touching counts.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.core.geometry import box_corners, boxes_intersect, points_in_polygon
from evalkit.core.scene import PACIFICA, EgoFootprint
from evalkit.core.types import StateIndex as S

BOUNDARY_EPS_M = 1e-9

__all__ = [
    "box_corners",
    "box_hits",
    "boxes_intersect",
    "ego_coords",
    "points_in_ring",
    "RingSet",
    "segments_intersect_boxes",
    "boxes_intersect_ring",
]


def ego_coords(states: np.ndarray, footprint: EgoFootprint = PACIFICA) -> np.ndarray:
    """(..., 5, 2): the ego box corners FL, RL, RR, FR and the centre, from rear-axle states (..., 11) and the box
    ``footprint``."""
    heading = states[..., S.HEADING]
    c, s = np.cos(heading), np.sin(heading)
    cx = states[..., S.X] + footprint.rear_axle_to_center_m * c
    cy = states[..., S.Y] + footprint.rear_axle_to_center_m * s
    hl, hw = footprint.half_length_m, footprint.half_width_m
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
    x0, y0 = ring[None, :, 0], ring[None, :, 1]
    x1, y1 = np.roll(ring[:, 0], -1)[None], np.roll(ring[:, 1], -1)[None]
    inside, on_edge = _edge_tests(pts[:, 0:1], pts[:, 1:2], x0, y0, x1, y1)
    return (np.sum(inside, axis=1) % 2 == 1) & ~np.any(on_edge, axis=1)


def _edge_tests(px, py, x0, y0, x1, y1) -> tuple[np.ndarray, np.ndarray]:
    """Per (point, edge) pair, broadcast: whether the edge crosses the rightward ray from the point (even-odd rule,
    half-open in y), and whether the point lies on the edge (collinear within 1e-9 m and within its extent)."""
    crosses = (y0 > py) != (y1 > py)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (py - y0) * (x1 - x0) / (y1 - y0)
    ex, ey = x1 - x0, y1 - y0
    cross = ex * (py - y0) - ey * (px - x0)
    length = np.hypot(ex, ey)
    dot = (px - x0) * ex + (py - y0) * ey
    on_edge = (
        (np.abs(cross) <= BOUNDARY_EPS_M * np.maximum(length, 1.0))
        & (dot >= -BOUNDARY_EPS_M)
        & (dot <= length**2 + BOUNDARY_EPS_M)
    )
    return crosses & (px < x_at), on_edge


EDGES_PER_SLAB = 8
"""A ring of R vertices is cut into about R / 8 horizontal slabs of equal height (at least one)."""


@dataclass(frozen=True, eq=False)
class RingSet:
    """Simple rings (K) with every edge filed under the horizontal slabs of its own ring that it spans, so that a
    point is tested against the few edges of its slab instead of all of them: what makes the scorer's cost
    independent of how finely a map's arcs are sampled. Build it once per set of rings (:meth:`of`); then
    :meth:`contains` tests any number of points against every ring in one vectorised pass.

    It gives exactly :func:`points_in_ring`'s answer (bit for bit): :func:`_edge_tests`' per-edge arithmetic, in
    the same order, on a superset of the edges that can matter. An edge crosses a point's ray only if the
    point's y lies in the edge's y-range, and it holds the point within 1e-9 m only if y lies within
    ``2e-9 max(1, 1 / length)`` of it; the slab bounds are padded by twice that, and the slab of a y is a monotone
    function of it, so no such edge is ever filed elsewhere. A zero-length edge (which :func:`points_in_ring` finds
    every point "on") is filed under every slab of its ring."""

    boxes: np.ndarray
    """(K, 2, 2) bounding boxes (min, max) [m]."""
    slab_y0: np.ndarray
    slab_height: np.ndarray
    num_slabs: np.ndarray
    first_slab: np.ndarray
    """(K,) per ring: the y [m] its slabs start at, their height [m], how many, and the index of its first slab."""
    slab_start: np.ndarray
    """(total slabs + 1,) offsets into ``slab_edges`` (compressed rows)."""
    slab_edges: np.ndarray
    edge_rows: np.ndarray
    """(8, E) per edge, ring after ring (``slab_edges`` indexes the columns): x0, y0, x1, y1 [m], the vector
    x1 - x0, y1 - y0, the on-edge tolerance 1e-9 max(length, 1) and the squared length, as :func:`_edge_tests`
    computes them, one row each so that one gather fetches all of them."""

    @classmethod
    def of(cls, rings) -> RingSet:
        rings = [np.asarray(r, dtype=np.float64) for r in rings]
        boxes = np.array([[r.min(axis=0), r.max(axis=0)] for r in rings]).reshape(len(rings), 2, 2)
        num_slabs = np.array([max(1, len(r) // EDGES_PER_SLAB) for r in rings], dtype=np.int64)
        span = boxes[:, 1, 1] - boxes[:, 0, 1]
        height = np.where(span > 0, span / num_slabs, 1.0)
        first_slab = np.concatenate([[0], np.cumsum(num_slabs)[:-1]]).astype(np.int64)
        if rings:
            start = np.vstack(rings)
            end = np.vstack([np.roll(r, -1, axis=0) for r in rings])
            ring_of = np.repeat(np.arange(len(rings)), [len(r) for r in rings])
        else:
            start = end = np.zeros((0, 2))
            ring_of = np.zeros(0, dtype=np.int64)
        vectors = end - start
        length = np.hypot(vectors[:, 0], vectors[:, 1])
        with np.errstate(divide="ignore"):
            pad = np.where(length > 0, 4.0 * BOUNDARY_EPS_M * np.maximum(1.0, 1.0 / length), np.inf)
        y_lo = np.minimum(start[:, 1], end[:, 1]) - pad
        y_hi = np.maximum(start[:, 1], end[:, 1]) + pad
        y0, h, n = boxes[ring_of, 0, 1], height[ring_of], num_slabs[ring_of]
        with np.errstate(invalid="ignore"):
            lo = np.clip(np.floor((y_lo - y0) / h), 0, n - 1).astype(np.int64)
            hi = np.clip(np.floor((y_hi - y0) / h), 0, n - 1).astype(np.int64)
        count = hi - lo + 1
        edge_of_entry = np.repeat(np.arange(len(start)), count)
        offset = np.arange(len(edge_of_entry)) - np.repeat(np.cumsum(count) - count, count)
        slab_of_entry = first_slab[ring_of][edge_of_entry] + lo[edge_of_entry] + offset
        order = np.argsort(slab_of_entry, kind="stable")
        slab_start = np.searchsorted(slab_of_entry[order], np.arange(int(num_slabs.sum()) + 1))
        rows = np.vstack([start.T, end.T, vectors.T, BOUNDARY_EPS_M * np.maximum(length, 1.0), length**2])
        return cls(boxes, boxes[:, 0, 1].copy(), height, num_slabs, first_slab, slab_start, edge_of_entry[order], rows)

    def __len__(self) -> int:
        return len(self.boxes)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(K, ...) strict interior test of points (..., 2) in every ring (on the boundary counts as outside), as
        :func:`points_in_ring` per ring; a point outside a ring's bounding box is not tested against its edges."""
        shape = points.shape[:-1]
        pts = points.reshape(-1, 2)
        out = np.zeros((len(self), len(pts)), dtype=bool)
        if not len(self) or not len(pts):
            return out.reshape((len(self),) + shape)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        near = np.flatnonzero(np.all(self.boxes[:, 1] > lo, axis=1) & np.all(self.boxes[:, 0] < hi, axis=1))
        boxes = self.boxes[near]
        candidate = (
            (pts[None, :, 0] > boxes[:, None, 0, 0])
            & (pts[None, :, 0] < boxes[:, None, 1, 0])
            & (pts[None, :, 1] > boxes[:, None, 0, 1])
            & (pts[None, :, 1] < boxes[:, None, 1, 1])
        )
        ring, point = np.nonzero(candidate)
        ring = near[ring]
        if len(ring):
            slab = (
                np.clip(
                    np.floor((pts[point, 1] - self.slab_y0[ring]) / self.slab_height[ring]), 0, self.num_slabs[ring] - 1
                ).astype(np.int64)
                + self.first_slab[ring]
            )
            first, count = self.slab_start[slab], self.slab_start[slab + 1] - self.slab_start[slab]
            pair = np.repeat(np.arange(len(ring)), count)
            entry = np.repeat(first - (np.cumsum(count) - count), count) + np.arange(len(pair))
            x0, y0, x1, y1, ex, ey, tolerance, length_sq = self.edge_rows[:, self.slab_edges[entry]]
            px, py = pts.T[:, point[pair]]
            rx, ry = px - x0, py - y0
            with np.errstate(divide="ignore", invalid="ignore"):
                crossing = ((y0 > py) != (y1 > py)) & (px < x0 + ry * ex / ey)
            # :func:`_edge_tests`' on-edge rule, its dot product only where the cross product already allows it
            maybe = np.flatnonzero(np.abs(ex * ry - ey * rx) <= tolerance)
            dot = rx[maybe] * ex[maybe] + ry[maybe] * ey[maybe]
            on_edge = (dot >= -BOUNDARY_EPS_M) & (dot <= length_sq[maybe] + BOUNDARY_EPS_M)
            odd = np.bincount(pair, weights=crossing, minlength=len(ring)) % 2 == 1
            touching = np.bincount(pair[maybe], weights=on_edge, minlength=len(ring)) > 0
            out[ring, point] = odd & ~touching
        return out.reshape((len(self),) + shape)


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
    overlap = (
        np.maximum(np.minimum(p0[..., 0], p1[..., 0]), np.minimum(q0[..., 0], q1[..., 0]))
        <= np.minimum(np.maximum(p0[..., 0], p1[..., 0]), np.maximum(q0[..., 0], q1[..., 0]))
    ) & (
        np.maximum(np.minimum(p0[..., 1], p1[..., 1]), np.minimum(q0[..., 1], q1[..., 1]))
        <= np.minimum(np.maximum(p0[..., 1], p1[..., 1]), np.maximum(q0[..., 1], q1[..., 1]))
    )
    return np.where(collinear, overlap, proper)


def _in_convex_closed(points: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """Points (..., 2) inside or on convex quads (..., 4, 2) given counter-clockwise or clockwise."""
    nxt = np.roll(corners, -1, axis=-2)
    cross = (nxt[..., 0] - corners[..., 0]) * (points[..., None, 1] - corners[..., 1]) - (
        nxt[..., 1] - corners[..., 1]
    ) * (points[..., None, 0] - corners[..., 0])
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
    flat = corners.reshape(-1, 4, 2)
    # only boxes whose bounding box meets the ring's (touching included) can intersect it
    near = np.all((flat.min(axis=1) <= ring.max(axis=0)) & (flat.max(axis=1) >= ring.min(axis=0)), axis=1)
    out = np.zeros(len(flat), dtype=bool)
    if near.any():
        out[near] = _boxes_intersect_ring_exact(flat[near], ring)
    return out.reshape(shape)


def _boxes_intersect_ring_exact(boxes: np.ndarray, ring: np.ndarray) -> np.ndarray:
    ring_in_box = _in_convex_closed(ring[None, :, :], boxes[:, None, :, :]).any(axis=1)
    box_in_ring = points_in_polygon(boxes.reshape(-1, 2), ring).reshape(-1, 4).any(axis=1)
    b0, b1 = boxes, np.roll(boxes, -1, axis=1)
    r0, r1 = ring, np.roll(ring, -1, axis=0)
    edges = _segments_touch(b0[:, :, None, :], b1[:, :, None, :], r0[None, None], r1[None, None]).any(axis=(1, 2))
    return ring_in_box | box_in_ring | edges
