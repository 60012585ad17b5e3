"""Small vectorised 2-D geometry shared by the world simulation (no shapely). Units: metres, radians."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def box_corners(x, y, heading, length, width) -> np.ndarray:
    """Corners (..., 4, 2) of oriented boxes centred at (x, y): front-left, rear-left, rear-right, front-right."""
    x, y, heading, length, width = np.broadcast_arrays(
        *(np.asarray(a, dtype=np.float64) for a in (x, y, heading, length, width))
    )
    c, s = np.cos(heading), np.sin(heading)
    hl, hw = length / 2.0, width / 2.0
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=np.float64)
    dx = signs[:, 0] * hl[..., None]
    dy = signs[:, 1] * hw[..., None]
    return np.stack(
        [x[..., None] + c[..., None] * dx - s[..., None] * dy, y[..., None] + s[..., None] * dx + c[..., None] * dy], -1
    )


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
    touching counts as overlapping. The same test as :func:`boxes_intersect` without building corners.

    Written on the vectors' components: each dot product is x1 x2 + y1 y2, which is what ``np.sum`` of the
    products over a last axis of two gives, so the answer is the same to the bit as the stacked form."""
    d = np.asarray(cb, dtype=np.float64) - np.asarray(ca, dtype=np.float64)
    dx, dy = d[..., 0], d[..., 1]
    ua = (np.cos(ha), np.sin(ha))
    va = (-np.sin(ha), np.cos(ha))
    ub = (np.cos(hb), np.sin(hb))
    vb = (-np.sin(hb), np.cos(hb))
    dot = lambda p, q: p[0] * q[0] + p[1] * q[1]
    overlap = np.ones(np.broadcast_shapes(d.shape[:-1], np.shape(ha), np.shape(hb)), dtype=bool)
    for axis in (ua, va, ub, vb):
        ra = la / 2 * np.abs(dot(axis, ua)) + wa / 2 * np.abs(dot(axis, va))
        rb = lb / 2 * np.abs(dot(axis, ub)) + wb / 2 * np.abs(dot(axis, vb))
        overlap &= np.abs(dot((dx, dy), axis)) <= ra + rb
    return overlap


def point_polyline_distance(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Euclidean distance [m] from points (M, 2) to a polyline (P, 2)."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    return np.min(segment_distances(points, polyline[:-1], polyline[1:] - polyline[:-1]), axis=1)


def segment_distances(points: np.ndarray, starts: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(M, S) Euclidean distance [m] from each point (M, 2) to each segment from ``starts`` (S, 2) along
    ``vectors`` (S, 2), e.g. the segments of several polylines at once."""
    denom = np.maximum(np.sum(vectors * vectors, axis=1), 1e-12)
    t = np.clip(np.einsum("mpk,pk->mp", points[:, None, :] - starts[None], vectors) / denom, 0.0, 1.0)
    closest = starts[None] + t[..., None] * vectors[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=-1)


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


def points_in_polygon_grid(xs: np.ndarray, ys: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """:func:`points_in_polygon` of every grid point ``(xs[j], ys[i])`` as an (len(ys), len(xs)) mask, the same
    answer bit for bit (the same crossing abscissae, computed by the same operations), by scanlines: a grid row shares
    its edge crossings, so each row sorts its crossings once and counts those right of each x by binary search,
    O(rows x edges + points x log edges) instead of O(points x edges)."""
    xs, ys = np.asarray(xs, dtype=np.float64), np.asarray(ys, dtype=np.float64)
    x0, y0 = ring[:, 0][None], ring[:, 1][None]
    x1, y1 = np.roll(ring[:, 0], -1)[None], np.roll(ring[:, 1], -1)[None]
    y = ys[:, None]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    x_at = np.sort(np.where(crosses, x_at, -np.inf), axis=1)  # an edge the row does not cross is never right of x
    edges = x_at.shape[1]
    right_of = (
        edges - np.stack([np.searchsorted(row, xs, side="right") for row in x_at])
        if len(ys)
        else np.zeros((0, len(xs)), int)
    )
    return right_of % 2 == 1


def lane_polygon(centerline: np.ndarray, width_m: float) -> np.ndarray:
    """A lane's ring (2P, 2) from its centreline and width: the left edge forward, the right edge backward."""
    d = np.gradient(centerline, axis=0)
    n = np.stack([-d[:, 1], d[:, 0]], axis=-1)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    left = centerline + n * width_m / 2.0
    right = centerline - n * width_m / 2.0
    return np.vstack([left, right[::-1]])


SEGMENT_BLOCK = 8
"""Consecutive segments grouped under one bounding circle by :func:`near_segments`."""


@dataclass(frozen=True)
class SegmentBlocks:
    """Polylines (A, P, 2) with their segments grouped in blocks of :data:`SEGMENT_BLOCK` consecutive ones, each
    under a circle through its farthest endpoint (centres (A, blocks, 2), radii (A, blocks) [m]). Built once per
    set of polylines; :func:`near_segments` queries it."""

    polylines: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    lengths: np.ndarray
    """(A, P - 1) segment lengths [m] (``np.linalg.norm`` of each segment)."""

    @classmethod
    def of(cls, polylines: np.ndarray) -> SegmentBlocks:
        num_vertices = polylines.shape[1]
        num_blocks = -(-(num_vertices - 1) // SEGMENT_BLOCK)
        vertex = np.minimum(np.arange(num_blocks * SEGMENT_BLOCK + 1), num_vertices - 1)
        ends = polylines[:, vertex]  # a block's 9 endpoints are ends[:, 8 b : 8 b + 9]
        block_pts = np.stack(
            [ends[:, i : i + num_blocks * SEGMENT_BLOCK : SEGMENT_BLOCK] for i in range(SEGMENT_BLOCK + 1)], axis=2
        )
        centres = 0.5 * (block_pts.min(axis=2) + block_pts.max(axis=2))
        radii = np.sqrt(np.max(np.sum((block_pts - centres[:, :, None]) ** 2, axis=-1), axis=2)) * (1 + 1e-12) + 1e-9
        return cls(polylines, centres, radii, np.linalg.norm(np.diff(polylines, axis=1), axis=-1))


def near_segments(
    points: np.ndarray, blocks: SegmentBlocks | np.ndarray, bound_m: np.ndarray
) -> tuple[np.ndarray, ...]:
    """Which segments of which polyline may lie within ``bound_m`` of which point: a superset, never missing one.

    ``points`` (M, 2), ``blocks`` the :class:`SegmentBlocks` of polylines (A, P, 2) (or the polylines themselves),
    ``bound_m`` (A, M) [m] (inf: every segment; NaN or negative: none). A block whose circle is farther than the
    bound from a point is skipped whole (every segment of it is farther). Returns flat (path, point, segment) index
    arrays sorted by path, point and then segment, and ``group_start``, where each (path, point) group starts.
    """
    if not isinstance(blocks, SegmentBlocks):
        blocks = SegmentBlocks.of(blocks)
    num_segments = blocks.polylines.shape[1] - 1
    gap = np.hypot(
        points[None, :, None, 0] - blocks.centres[:, None, :, 0],
        points[None, :, None, 1] - blocks.centres[:, None, :, 1],
    )
    path, point, block = np.nonzero(gap - blocks.radii[:, None, :] <= bound_m[:, :, None])  # (A, M, blocks) row-major
    first_seg = block * SEGMENT_BLOCK
    count = np.minimum(first_seg + SEGMENT_BLOCK, num_segments) - first_seg
    reps = np.repeat(np.arange(len(block)), count)
    seg = np.repeat(first_seg - (np.cumsum(count) - count), count) + np.arange(len(reps))
    pair_path, pair_point = path[reps], point[reps]
    key = pair_path * len(points) + pair_point
    new_group = np.ones(len(key), dtype=bool)
    new_group[1:] = key[1:] != key[:-1]
    return pair_path, pair_point, seg, np.flatnonzero(new_group)


def group_first_argmin(values: np.ndarray, group_start: np.ndarray) -> np.ndarray:
    """Per group of consecutive ``values`` (groups start at ``group_start``), the flat index of its smallest value,
    the first one on ties (as ``np.argmin``)."""
    mins = np.minimum.reduceat(values, group_start)
    counts = np.diff(np.append(group_start, len(values)))
    index = np.where(values == np.repeat(mins, counts), np.arange(len(values)), len(values))
    return np.minimum.reduceat(index, group_start)


def project_to_polyline_near(points: np.ndarray, polyline: np.ndarray, bound_m) -> tuple[np.ndarray, np.ndarray]:
    """:func:`project_to_polyline` for the points whose |offset| it gives is within ``bound_m`` [m] (scalar or
    (M,)), bit for bit: the same arithmetic on the segments :func:`near_segments` keeps plus the first and the last
    segment of the polyline; the other points get s = NaN and offset = inf. Far cheaper when most points are far
    from a long polyline.

    The end segments are there for a quirk of :func:`project_to_polyline` it keeps: a point exactly on the line of
    its closest segment has offset 0 (the sign of a zero cross product), however far beyond the segment's end it
    lies, which happens beyond the polyline's ends (e.g. an object on a straight lane's centre line behind a path
    cut from it). At an inner vertex the same can only happen where the polyline turns by 90 degrees or more."""
    points = np.atleast_2d(np.asarray(points, dtype=np.float64))
    bound = np.broadcast_to(np.asarray(bound_m, dtype=np.float64), (len(points),))
    s_out, d_out = np.full(len(points), np.nan), np.full(len(points), np.inf)
    num_segments = len(polyline) - 1
    if not len(points):
        return s_out, d_out
    _, point, seg, _ = near_segments(points, polyline[None], bound[None])
    everyone = np.arange(len(points))
    point = np.concatenate([everyone, point, everyone])  # every point also tries the first and the last segment
    seg = np.concatenate([np.zeros(len(points), dtype=seg.dtype), seg, np.full(len(points), num_segments - 1)])
    order = np.argsort(point, kind="stable")  # segments stay ascending within a point (a repeat is harmless)
    point, seg = point[order], seg[order]
    group_start = np.flatnonzero(np.diff(point, prepend=-1) != 0)
    a, ab = polyline[:-1], polyline[1:] - polyline[:-1]
    seg_len = np.maximum(np.linalg.norm(ab, axis=1), 1e-12)
    p, a_pair, ab_pair = points[point], a[seg], ab[seg]
    t = np.clip(np.einsum("nk,nk->n", p - a_pair, ab_pair) / seg_len[seg] ** 2, 0.0, 1.0)
    closest = a_pair + t[:, None] * ab_pair
    dist = np.linalg.norm(p - closest, axis=-1)
    best = group_first_argmin(dist, group_start)
    who, sb = point[best], seg[best]
    rel = points[who] - closest[best]
    offset = np.sign(ab[sb, 0] * rel[:, 1] - ab[sb, 1] * rel[:, 0]) * dist[best]
    near = np.abs(offset) <= bound[who]
    s_out[who[near]] = (polyline_arclength(polyline)[sb] + t[best] * seg_len[sb])[near]
    d_out[who[near]] = offset[near]
    return s_out, d_out
