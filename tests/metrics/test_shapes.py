"""Scorer geometry against brute-force references (dense sampling) on random inputs, with boundary cases."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evalkit.core.geometry import box_corners, point_polyline_distance, project_to_polyline
from evalkit.metrics.shapes import RingSet, boxes_intersect_ring, ego_coords, points_in_ring, segments_intersect_boxes

coord = st.floats(-5, 5, allow_subnormal=False)
size = st.floats(0.3, 4, allow_subnormal=False)
angle = st.floats(-np.pi, np.pi, allow_subnormal=False)


def _box_points(cx, cy, h, length, width, n=41):
    u = np.linspace(-0.5, 0.5, n)
    g = np.stack(np.meshgrid(u, u), -1).reshape(-1, 2) * [length, width]
    return np.column_stack(
        [cx + np.cos(h) * g[:, 0] - np.sin(h) * g[:, 1], cy + np.sin(h) * g[:, 0] + np.cos(h) * g[:, 1]]
    )


@settings(max_examples=200, deadline=None)
@given(coord, coord, coord, coord, coord, coord, angle, size, size)
def test_segment_vs_box_agrees_with_dense_sampling(x0, y0, x1, y1, cx, cy, h, length, width):
    box = box_corners(cx, cy, h, length, width)
    hit = bool(segments_intersect_boxes(np.array([x0, y0]), np.array([x1, y1]), box))
    t = np.linspace(0, 1, 400)[:, None]
    samples = np.array([x0, y0]) * (1 - t) + np.array([x1, y1]) * t
    local = samples - [cx, cy]
    lon = local[:, 0] * np.cos(h) + local[:, 1] * np.sin(h)
    lat = -local[:, 0] * np.sin(h) + local[:, 1] * np.cos(h)
    clearly_inside = (np.abs(lon) < length / 2 - 1e-6) & (np.abs(lat) < width / 2 - 1e-6)
    if clearly_inside.any():
        assert hit
    margin = np.maximum(np.abs(lon) - length / 2, np.abs(lat) - width / 2)
    if margin.min() > 0.05:  # every sample clearly outside: a hit would be wrong
        assert not hit


def test_segment_touching_a_corner_counts():
    box = box_corners(0.0, 0.0, 0.0, 2.0, 2.0)
    assert segments_intersect_boxes(np.array([1.0, 1.0]), np.array([3.0, 3.0]), box)
    assert not segments_intersect_boxes(np.array([1.01, 1.01]), np.array([3.0, 3.0]), box)


def test_points_on_a_boundary_are_outside():
    square = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    pts = np.array([[2.0, 2.0], [4.0, 2.0], [0.0, 0.0], [2.0, 4.0], [4.0 + 1e-6, 2.0], [3.999, 3.999]])
    assert points_in_ring(pts, square).tolist() == [True, False, False, False, False, True]


@settings(max_examples=100, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-20, 20, allow_subnormal=False), st.floats(-20, 20, allow_subnormal=False)),
        min_size=2,
        max_size=6,
    ),
    coord,
    coord,
)
def test_polyline_distance_and_projection_against_dense_sampling(vertices, px, py):
    line = np.array(vertices)
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    if seg.min() < 1e-3:
        return
    dense = np.vstack([a + np.linspace(0, 1, 2001)[:, None] * (b - a) for a, b in zip(line[:-1], line[1:])])
    d_dense = np.min(np.linalg.norm(dense - [px, py], axis=1))
    d = point_polyline_distance(np.array([[px, py]]), line)[0]
    assert d <= d_dense + 1e-9 and d >= d_dense - 0.02
    s, _ = project_to_polyline(np.array([[px, py]]), line)
    assert 0.0 <= s[0] <= seg.sum() + 1e-9


def test_box_vs_ring_touching_and_containment():
    ring = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 2.0], [0.0, 2.0]])
    assert boxes_intersect_ring(box_corners(5.0, 1.0, 0.0, 1.0, 1.0), ring)  # inside
    assert boxes_intersect_ring(box_corners(5.0, 3.0, 0.0, 2.0, 2.0), ring)  # edge touches y = 2
    assert not boxes_intersect_ring(box_corners(5.0, 3.1, 0.0, 2.0, 2.0), ring)
    assert boxes_intersect_ring(box_corners(5.0, 1.0, 0.3, 30.0, 30.0), ring)  # ring inside the box


def test_ego_corners_follow_the_pacifica_footprint():
    state = np.zeros(11)
    state[2] = np.pi / 2  # facing north
    c = ego_coords(state)
    assert np.allclose(c[4], [0.0, 1.461])  # centre 1.461 m ahead of the rear axle
    assert np.allclose(c[0], [-1.1485, 1.461 + 2.588])  # front-left
    assert np.allclose(c[2], [1.1485, 1.461 - 2.588])  # rear-right


def _star(n, cx=0.0, cy=0.0, r=10.0, seed=0):
    """A non-convex simple ring of n vertices (a wobbly star), counter-clockwise."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    radius = r * (1 + 0.3 * np.sin(7 * t) + 0.05 * np.random.default_rng(seed).random(n))
    return np.column_stack([cx + radius * np.cos(t), cy + radius * np.sin(t)])


def test_the_slab_index_answers_exactly_as_the_ring_by_ring_test():
    """Random points, every vertex and every edge midpoint (boundary points, outside by the rule) against coarse,
    dense (700-vertex), axis-aligned and overlapping rings, and a ring with a zero-length edge."""
    square = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])
    repeated = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]])  # every point is "on" its 0 edge
    rings = [_star(12), _star(700, 3.0, -2.0, seed=1), square, _star(40, 20.0, 5.0, 4.0, seed=2), repeated]
    rng = np.random.default_rng(0)
    points = np.vstack([rng.uniform(-15, 26, (3000, 2))] + [np.vstack([r, (r + np.roll(r, -1, 0)) / 2]) for r in rings])
    got = RingSet.of(rings).contains(points[None])
    assert got.shape == (len(rings), 1, len(points))
    for k, ring in enumerate(rings):
        assert np.array_equal(got[k].reshape(-1), points_in_ring(points, ring)), k
    assert got[1].sum() > 500 and got[0].sum() > 500 and not got[4].any()
    vertices_and_midpoints = got[1].reshape(-1)[3000 + 2 * sum(map(len, rings[:1])) :][: 2 * 700]
    assert not vertices_and_midpoints.any()  # on the boundary: outside
    assert RingSet.of([square]).contains(np.array([[2.0, 2.0], [4.0, 2.0], [5.0, 2.0]])).tolist() == [
        [True, False, False]
    ]


def test_an_empty_ring_set_and_no_points():
    assert RingSet.of([]).contains(np.zeros((3, 5, 2))).shape == (0, 3, 5)
    assert RingSet.of([_star(12)]).contains(np.zeros((0, 2))).shape == (1, 0)
