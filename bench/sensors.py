"""Rendering one 4-view camera frame (32x64 each): the embreex engine vs the pure-numpy analytic caster, measured
in the same run on the same scenes (navhard-mini originals), plus the once-per-scene ground texture against its
road mask rasterised point by point (the code the scanline fill replaced; the pixels are the same, see
tests/core/test_sensors.py).

Run: ``python bench/sensors.py``.
"""

from __future__ import annotations

import time

import numpy as np
from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.core.geometry import points_in_polygon
from evalkit.core.scene import PolygonKind
from evalkit.core.sensors import world
from evalkit.core.sensors.camera import CameraRig, default_engine, render_scene_frame
from evalkit.core.sensors.world import ground_texture
from evalkit.scenarios.schema import load_scene
from evalkit.scenarios.splits import ensure_split, read_manifest


def road_mask_point_by_point(scene) -> np.ndarray:
    """The texture's road mask as it was computed before the scanline fill: every grid point in a polygon's bounding
    box tested against every edge."""
    n = int(2 * world.TEXTURE_HALF_EXTENT_M / world.TEXTURE_RESOLUTION_M)
    origin = scene.ego.current_pose[:2] - world.TEXTURE_HALF_EXTENT_M
    cells = (np.arange(n) + 0.5) * world.TEXTURE_RESOLUTION_M
    gx, gy = np.meshgrid(origin[0] + cells, origin[1] + cells)
    pts = np.column_stack([gx.ravel(), gy.ravel()])
    road = np.zeros(len(pts), bool)
    for pg in scene.map.polygons:
        if pg.kind in (PolygonKind.ROADBLOCK, PolygonKind.INTERSECTION, PolygonKind.CARPARK):
            near = np.all((pts >= pg.ring.min(axis=0)) & (pts <= pg.ring.max(axis=0)), axis=1)
            if near.any():
                road[near] |= points_in_polygon(pts[near], pg.ring)
    return road


def main() -> None:
    bench_parser(__doc__, "about 17 s").parse_args()
    directory = ensure_split("navhard-mini")
    rows = read_manifest(directory)["scenes"]
    scenes = [load_scene(directory / f"{r['token']}.json") for r in rows if r["role"] == "original"]
    rig = CameraRig()
    t = time.perf_counter()
    textures = [ground_texture(s) for s in scenes]
    t_tex = (time.perf_counter() - t) / len(scenes)
    t = time.perf_counter()
    for s in scenes:
        road_mask_point_by_point(s)
    t_mask = (time.perf_counter() - t) / len(scenes)
    results = {}
    for engine in ("embree", "numpy"):
        if engine == "embree" and default_engine() != "embree":
            continue
        for s, tex in zip(scenes, textures):  # warm-up
            render_scene_frame(s, rig, texture=tex, engine=engine)
        t = time.perf_counter()
        for _ in range(5):
            for s, tex in zip(scenes, textures):
                render_scene_frame(s, rig, texture=tex, engine=engine)
        results[engine] = (time.perf_counter() - t) / (5 * len(scenes))
    rays = len(rig.yaws_rad) * rig.width * rig.height
    print(
        f"{len(scenes)} scenes, {rays} rays per frame; ground texture {t_tex * 1e3:.0f} ms once per scene, against "
        f"{t_mask * 1e3:.0f} ms for its road mask alone point by point ({t_mask / t_tex:.1f}x)"
    )
    for engine, sec in results.items():
        print(f"{engine:6s}: {sec * 1e3:6.2f} ms per 4-view frame ({rays / sec / 1e6:.2f} M rays/s)")
    if len(results) == 2:
        print(f"embree is {results['numpy'] / results['embree']:.1f}x faster than the numpy fallback")


if __name__ == "__main__":
    main()
