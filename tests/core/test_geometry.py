import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from evalkit.core.geometry import (
    box_corners,
    boxes_intersect,
    lane_polygon,
    point_polyline_distance,
    points_in_polygon,
    points_in_polygon_grid,
    project_to_polyline,
    project_to_polyline_near,
)

coord = st.floats(-6, 6, allow_subnormal=False)
size = st.floats(0.2, 5, allow_subnormal=False)
angle = st.floats(-np.pi, np.pi, allow_subnormal=False)


def _dense_inside(corners, pts):
    return points_in_polygon(pts, corners)


@settings(max_examples=150, deadline=None)
@given(coord, coord, angle, size, size, coord, coord, angle, size, size)
def test_sat_agrees_with_dense_sampling(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    a = box_corners(x1, y1, h1, l1, w1)
    b = box_corners(x2, y2, h2, l2, w2)
    hit = bool(boxes_intersect(a, b))
    u = np.linspace(-0.5, 0.5, 41)
    grid = np.stack(np.meshgrid(u, u), -1).reshape(-1, 2)
    pts_a = np.column_stack(
        [
            x1 + np.cos(h1) * grid[:, 0] * l1 - np.sin(h1) * grid[:, 1] * w1,
            y1 + np.sin(h1) * grid[:, 0] * l1 + np.cos(h1) * grid[:, 1] * w1,
        ]
    )
    sampled = bool(points_in_polygon(pts_a, b).any())
    if sampled:
        assert hit  # sampling can only miss contacts, never invent them
    if not hit:
        assert not sampled


def test_sat_touching_counts_and_separated_does_not():
    a = box_corners(0.0, 0.0, 0.0, 2.0, 2.0)
    assert boxes_intersect(a, box_corners(2.0, 0.0, 0.0, 2.0, 2.0))  # edges touch
    assert not boxes_intersect(a, box_corners(2.01, 0.0, 0.0, 2.0, 2.0))
    assert boxes_intersect(a, box_corners(0.0, 0.0, 0.3, 0.5, 0.5))  # containment


def test_points_in_polygon_handles_a_keyhole_annulus():
    from evalkit.scenarios.generators.road_shapes import annulus_ring

    ring = annulus_ring(10.0, 20.0)
    pts = np.array([[0.0, 0.0], [15.0, 0.3], [0.0, -15.0], [25.0, 0.0]])
    assert points_in_polygon(pts, ring).tolist() == [False, True, True, False]


def test_polyline_distance_and_projection():
    line = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    pts = np.array([[5.0, 2.0], [12.0, 5.0], [-3.0, -4.0]])
    assert np.allclose(point_polyline_distance(pts, line), [2.0, 2.0, 5.0])
    s, lat = project_to_polyline(pts, line)
    assert np.allclose(s, [5.0, 15.0, 0.0])
    assert lat[0] > 0 and lat[1] < 0  # left of travel is positive


def test_lane_polygon_of_straight_lane():
    ring = lane_polygon(np.array([[0.0, 0.0], [10.0, 0.0]]), 4.0)
    assert points_in_polygon(np.array([[5.0, 1.9], [5.0, -2.1]]), ring).tolist() == [True, False]


@settings(max_examples=300, deadline=None)
@given(coord, coord, angle, size, size, coord, coord, angle, size, size)
def test_analytic_obb_test_equals_the_corner_sat(x1, y1, h1, l1, w1, x2, y2, h2, l2, w2):
    from evalkit.core.geometry import oriented_boxes_overlap

    a = box_corners(x1, y1, h1, l1, w1)
    b = box_corners(x2, y2, h2, l2, w2)
    corner = bool(boxes_intersect(a, b))
    analytic = bool(oriented_boxes_overlap(np.array([x1, y1]), h1, l1, w1, np.array([x2, y2]), h2, l2, w2))
    if corner != analytic:  # only exact-touching cases may differ, by float rounding
        gap = np.min(np.abs(np.linalg.norm(a[:, None] - b[None], axis=-1)))
        assert gap < 1e-6 or abs(abs(x1 - x2) - (l1 + l2) / 2) < 1e-9


def test_projection_near_a_polyline_is_the_full_projection_bit_for_bit():
    """Within the bound, :func:`project_to_polyline_near` equals :func:`project_to_polyline` exactly, including its
    quirk of offset 0 for a point on the line of an end segment far beyond it; beyond the bound it says (NaN, inf)."""
    rng = np.random.default_rng(0)
    zero_offsets = 0
    for trial in range(60):
        n = int(rng.integers(2, 200))
        if trial % 3 == 0:  # a straight lane on y = -2 with objects on its centre line, behind and beyond it
            line = np.column_stack([np.arange(n) + 5.0, np.full(n, -2.0)])
        else:
            heading = np.cumsum(rng.normal(0, 0.1, n))
            line = np.column_stack([np.cumsum(np.cos(heading)), np.cumsum(np.sin(heading))]) * rng.uniform(0.5, 3)
        points = np.vstack(
            [rng.uniform(line.min(0) - 20, line.max(0) + 20, (300, 2)), line + rng.normal(0, 0.01, line.shape)]
        )
        if trial % 3 == 0:
            points[:40, 1] = -2.0
        s, d = project_to_polyline(points, line)
        for bound in (np.inf, 3.0, rng.uniform(0, 5, len(points))):
            s_near, d_near = project_to_polyline_near(points, line, bound)
            keep = np.abs(d) <= np.broadcast_to(bound, len(points))
            assert np.array_equal(s[keep], s_near[keep]) and np.array_equal(d[keep], d_near[keep])
            assert np.all(np.isinf(d_near[~keep])) and np.all(np.isnan(s_near[~keep]))
            zero_offsets += int(np.sum((d == 0) & keep & (point_polyline_distance(points, line) > 3.0)))
    assert zero_offsets > 0  # the quirk case was exercised
    # and the comparison can fail: a bound of 0 keeps almost nothing
    assert np.isinf(project_to_polyline_near(points, line, 0.0)[1]).mean() > 0.5


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(3, 40), st.booleans())
def test_the_scanline_grid_fill_is_the_point_test_bit_for_bit(seed, vertices, on_the_grid):
    rng = np.random.default_rng(seed)
    xs, ys = (np.arange(24) + 0.5) * 0.25 - 3.0, (np.arange(17) + 0.5) * 0.25 - 2.0
    if on_the_grid:  # vertices on grid points and edges along grid rows: every tie the crossing rule has to break
        ring = np.column_stack([rng.choice(xs, vertices), rng.choice(ys, vertices)])
    else:  # a star-shaped, strongly concave ring
        angle = np.sort(rng.uniform(0, 2 * np.pi, vertices))
        ring = np.column_stack([np.cos(angle), np.sin(angle)]) * rng.uniform(0.3, 3.5, (vertices, 1))
    gx, gy = np.meshgrid(xs, ys)
    expected = points_in_polygon(np.column_stack([gx.ravel(), gy.ravel()]), ring).reshape(len(ys), len(xs))
    assert np.array_equal(points_in_polygon_grid(xs, ys, ring), expected)


def test_the_scanline_grid_fill_by_hand():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    inside = points_in_polygon_grid(np.array([-0.5, 0.5, 1.5, 2.5]), np.array([1.0, 3.0]), square)
    assert inside.tolist() == [[False, True, True, False], [False, False, False, False]]
    assert points_in_polygon_grid(np.array([1.0]), np.zeros(0), square).shape == (0, 1)
