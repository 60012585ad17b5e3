"""Rendering one 4-view camera frame (32x64 each): the embreex engine vs the pure-numpy analytic caster, measured
in the same run on the same scenes (navhard-mini originals), plus the once-per-scene ground texture.

Run: ``python bench/sensors.py``.
"""

from __future__ import annotations

import time


from evalkit.core.sensors.camera import CameraRig, default_engine, render_scene_frame
from evalkit.core.sensors.world import ground_texture
from scenarios.schema import load_scene
from scenarios.splits import ensure_split, read_manifest


def main() -> None:
    directory = ensure_split("navhard-mini")
    rows = read_manifest(directory)["scenes"]
    scenes = [load_scene(directory / f"{r['token']}.json") for r in rows if r["role"] == "original"]
    rig = CameraRig()
    t = time.perf_counter()
    textures = [ground_texture(s) for s in scenes]
    t_tex = (time.perf_counter() - t) / len(scenes)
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
    print(f"{len(scenes)} scenes, {rays} rays per frame; ground texture {t_tex * 1e3:.0f} ms once per scene")
    for engine, sec in results.items():
        print(f"{engine:6s}: {sec * 1e3:6.2f} ms per 4-view frame ({rays / sec / 1e6:.2f} M rays/s)")
    if len(results) == 2:
        print(f"embree is {results['numpy'] / results['embree']:.1f}x faster than the numpy fallback")


if __name__ == "__main__":
    main()
