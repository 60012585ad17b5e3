"""GeoWAM's planning latency on one CPU core, beside what the environment spends producing its input (rendering the
3 history frames x 4 views) and beside the constant-velocity baseline, measured in the same run on the same
scenes (navhard-mini originals). The target is 30 ms per plan on one core (issue 19; before it, "well under 100 ms").

Run: ``python bench/geowam.py [--checkpoint PATH]``.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.agents.base import agent_input_from_scene
from evalkit.agents.baselines import ConstantVelocityAgent
from evalkit.agents.geowam.agent import GeoWAMAgent
from evalkit.core.sensors.camera import CameraRig, render_scene_frame
from evalkit.core.sensors.world import ground_texture
from evalkit.scenarios.schema import load_scene
from evalkit.scenarios.splits import ensure_split, read_manifest

BUDGET_MS = 30.0


def _timed(fn, repeats: int) -> np.ndarray:
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return np.array(out) * 1e3


def main() -> None:
    parser = bench_parser(__doc__, "about 16 s")
    parser.add_argument("--checkpoint")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    torch.set_num_threads(1)
    directory = ensure_split("navhard-mini")
    rows = read_manifest(directory)["scenes"]
    scenes = [load_scene(directory / f"{r['token']}.json") for r in rows if r["role"] == "original"]
    rig = CameraRig()
    geowam = GeoWAMAgent(checkpoint=args.checkpoint, threads=1)
    geowam.initialize()
    cv = ConstantVelocityAgent()
    render_ms, plan_ms, cv_ms = [], [], []
    for scene in scenes:
        texture = ground_texture(scene)
        frames = []
        render_ms.append(
            _timed(
                lambda: frames.append([render_scene_frame(scene, rig, s, texture=texture) for s in (-10, -5, 0)]), 1
            )[0]
        )
        agent_input = agent_input_from_scene(scene, cameras=tuple(frames[-1]))
        geowam.compute_trajectory(agent_input)  # warm-up
        plan_ms.extend(_timed(lambda: geowam.compute_trajectory(agent_input), args.repeats))
        cv_ms.extend(_timed(lambda: cv.compute_trajectory(agent_input), args.repeats))
    plan, render, base = np.array(plan_ms), np.array(render_ms), np.array(cv_ms)
    print(f"{len(scenes)} scenes x {args.repeats}, torch {torch.__version__}, 1 thread")
    print(
        f"geowam plan          : p50 {np.median(plan):6.1f} ms  p95 {np.percentile(plan, 95):6.1f} ms  "
        f"({np.median(plan) / BUDGET_MS:.2f}x the {BUDGET_MS:.0f} ms target: {'met' if np.median(plan) <= BUDGET_MS else 'not met'})"
    )
    print(f"rendering its input  : p50 {np.median(render):6.1f} ms  (3 frames x 4 views, excluding the ground texture)")
    print(
        f"constant-velocity    : p50 {np.median(base) * 1e3:6.1f} us  (geowam is {np.median(plan) / np.median(base):.0f}x slower)"
    )


if __name__ == "__main__":
    main()
