"""Maps of recorded logs: lanes from their boundaries, roadblocks from same-direction neighbours, the ego's route
from the lanes its logged path drives on. The rules:

* **A lane** is its source centreline (or the mean of its boundaries), its own polygon (the left boundary, then the
  right one reversed; repeated vertices dropped, never closed by a repeated first vertex), its width the mean
  distance between its boundaries, its speed limit the source's or :data:`DEFAULT_SPEED_LIMIT_MPS` (NAVSIM's
  PDM-Closed takes 15 m/s where a map has none).
* **A roadblock** is a set of lanes joined by left / right neighbours that run the same way (their centrelines'
  directions within 90 degrees): the lanes NAVSIM's roadblock holds side by side.
* **Intersections:** a lane the source marks as inside an intersection is a connector, and its polygon an
  intersection polygon (the sources have no junction outlines).
* **The route** is every lane of the roadblocks the ego's logged rear axle passes through, from the current frame
  to the end of the log: at each sample the lane whose polygon holds the rear axle with the smallest heading error.
  Past the log's end it goes on along successors while a lane has exactly one, up to :data:`ROUTE_BEYOND_LOG_M`
  (where the road forks, the log does not say which way the driver went, so the route ends there).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from evalkit.core.frames import normalize_angle
from evalkit.core.geometry import points_in_polygon, project_to_polyline
from evalkit.core.scene import Lane, MapPolygon, PolygonKind

DEFAULT_SPEED_LIMIT_MPS = 15.0
ROUTE_BEYOND_LOG_M = 100.0
MIN_VERTEX_SPACING_M = 1e-3


def clean_ring(points: np.ndarray) -> np.ndarray:
    """A ring without repeated consecutive vertices and without a closing repeat of its first vertex."""
    pts = np.asarray(points, dtype=np.float64)[:, :2]
    keep = np.concatenate([[True], np.linalg.norm(np.diff(pts, axis=0), axis=1) > MIN_VERTEX_SPACING_M])
    pts = pts[keep]
    while len(pts) > 1 and np.linalg.norm(pts[-1] - pts[0]) <= MIN_VERTEX_SPACING_M:
        pts = pts[:-1]
    return pts


def _resample(line: np.ndarray, n: int) -> np.ndarray:
    seg = np.linalg.norm(np.diff(line, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] <= 0:
        return np.repeat(line[:1], n, axis=0)
    t = np.linspace(0.0, s[-1], n)
    return np.column_stack([np.interp(t, s, line[:, 0]), np.interp(t, s, line[:, 1])])


def lane_from_boundaries(
    lane_id: str,
    left: np.ndarray,
    right: np.ndarray,
    *,
    centerline: np.ndarray | None = None,
    speed_limit_mps: float | None = None,
    is_connector: bool = False,
    roadblock_id: str = "",
    successors=(),
    predecessors=(),
    left_neighbor=None,
    right_neighbor=None,
) -> Lane:
    """A :class:`~evalkit.core.scene.Lane` from its left and right boundaries (world [m], in the direction of
    travel). Raises ValueError naming the lane when its boundaries do not make a polygon."""
    left, right = clean_ring(left), clean_ring(right)
    if len(left) < 2 or len(right) < 2:
        raise ValueError(f"lane {lane_id}: a boundary has fewer than 2 distinct points")
    n = max(len(left), len(right), 10)
    l_res, r_res = _resample(left, n), _resample(right, n)
    width = float(np.mean(np.linalg.norm(l_res - r_res, axis=1)))
    if not width > 0.5:
        raise ValueError(f"lane {lane_id}: its boundaries are {width:.2f} m apart; expected a lane over 0.5 m wide")
    center = clean_ring(centerline) if centerline is not None else (l_res + r_res) / 2.0
    if len(center) < 2:
        raise ValueError(f"lane {lane_id}: its centreline has fewer than 2 distinct points")
    polygon = clean_ring(np.vstack([left, right[::-1]]))
    limit = DEFAULT_SPEED_LIMIT_MPS if speed_limit_mps is None else float(speed_limit_mps)
    if not limit > 0:
        raise ValueError(f"lane {lane_id}: speed limit {limit!r} m/s; expected a positive limit")
    return Lane(
        id=str(lane_id),
        centerline=center,
        width_m=width,
        speed_limit_mps=limit,
        is_connector=is_connector,
        roadblock_id=roadblock_id or str(lane_id),
        successors=tuple(map(str, successors)),
        predecessors=tuple(map(str, predecessors)),
        left_neighbor=None if left_neighbor is None else str(left_neighbor),
        right_neighbor=None if right_neighbor is None else str(right_neighbor),
        polygon=polygon,
    )


def _direction(lane: Lane) -> np.ndarray:
    d = lane.centerline[-1] - lane.centerline[0]
    return d / max(float(np.linalg.norm(d)), 1e-9)


def group_roadblocks(lanes: list[Lane]) -> list[Lane]:
    """The lanes with ``roadblock_id`` set to their roadblock: lanes joined by same-direction neighbours (a
    neighbour running the other way is the opposite carriageway, not a lane of this roadblock)."""
    by_id = {lane.id: lane for lane in lanes}
    parent = {lane.id: lane.id for lane in lanes}

    def root(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for lane in lanes:
        for other in (lane.left_neighbor, lane.right_neighbor):
            if other in by_id and float(_direction(lane) @ _direction(by_id[other])) > 0.0:
                parent[root(lane.id)] = root(other)
    return [replace(lane, roadblock_id=f"rb:{root(lane.id)}") for lane in lanes]


def intersection_polygons(lanes: list[Lane]) -> list[MapPolygon]:
    """An intersection polygon per connector lane (its own polygon)."""
    return [
        MapPolygon(f"intersection:{lane.id}", PolygonKind.INTERSECTION, lane.polygon)
        for lane in lanes
        if lane.is_connector and lane.polygon is not None
    ]


def lanes_along(lanes: list[Lane], path_pose: np.ndarray) -> list[str | None]:
    """For each pose of the path (P, 3) world, the id of the lane whose polygon holds its point with the smallest
    heading error (None where no lane does)."""
    pose = np.asarray(path_pose, dtype=np.float64).reshape(-1, 3)
    best_err = np.full(len(pose), np.inf)
    best: list[str | None] = [None] * len(pose)
    for lane in lanes:
        if lane.polygon is None or not len(pose):
            continue
        inside = np.flatnonzero(points_in_polygon(pose[:, :2], lane.polygon))
        if not len(inside):
            continue
        s, _ = project_to_polyline(pose[inside, :2], lane.centerline)
        stations = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(lane.centerline, axis=0), axis=1))])
        k = np.clip(np.searchsorted(stations, s) - 1, 0, len(lane.centerline) - 2)
        d = lane.centerline[k + 1] - lane.centerline[k]
        err = np.abs(normalize_angle(pose[inside, 2] - np.arctan2(d[:, 1], d[:, 0])))
        for i, e in zip(inside, err):
            if e < best_err[i]:
                best_err[i], best[i] = e, lane.id
    return best


def route_chain(lanes: list[Lane], path_pose: np.ndarray) -> list[str]:
    """The ids of the lanes the rear-axle path (P, 3) drives on, in order, each once."""
    return ordered_unique(lanes_along(lanes, path_pose))


def ordered_unique(ids: list[str | None]) -> list[str]:
    """The ids in first-seen order, each once, None left out."""
    return list(dict.fromkeys(i for i in ids if i is not None))


def route_lane_ids(lanes: list[Lane], chain: list[str]) -> tuple[str, ...]:
    """Every lane of the roadblocks of ``chain``."""
    blocks = {lane.roadblock_id for lane in lanes if lane.id in chain}
    return tuple(lane.id for lane in lanes if lane.roadblock_id in blocks)


def extend_unambiguous(lanes: list[Lane], chain: list[str], max_m: float = ROUTE_BEYOND_LOG_M) -> list[str]:
    """``chain`` continued along successors while the last lane has exactly one, for up to ``max_m`` metres."""
    by_id = {lane.id: lane for lane in lanes}
    out, gained = list(chain), 0.0
    while out and gained < max_m:
        successors = [s for s in by_id[out[-1]].successors if s in by_id and s not in out]
        if len(successors) != 1:
            break
        out.append(successors[0])
        gained += float(np.sum(np.linalg.norm(np.diff(by_id[successors[0]].centerline, axis=0), axis=1)))
    return out
