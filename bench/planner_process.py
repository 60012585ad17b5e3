"""What the supervised planner process costs per call: the same agent called in this process vs through
:class:`evalkit.run.planner_process.PlannerProcess` (pickled input over a pipe, the plan checked and sent back), on the
same scenes in the same run.

Two agents: constant velocity (ego status only: the smallest message) and the human (privileged: the whole scene
crosses the pipe). Printed per agent: ms per call in process, ms through the planner process, the difference, and
the ratio; then the time to start (and restart) a planner process.

Run: ``python bench/planner_process.py [--split navhard-mini] [--limit 60]``.
"""

from __future__ import annotations

import time

import numpy as np
from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.agents.base import agent_input_from_scene, call_agent
from evalkit.core.types import plan_poses
from evalkit.run.planner_process import PlannerProcess, load_agent, seed_everything
from evalkit.scenarios.schema import load_scene
from evalkit.scenarios.splits import ensure_split, scene_files


def _in_process(agent, scenes, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for scene, agent_input in scenes:
            seed_everything(0, scene.token)
            plan_poses(call_agent(agent, agent_input, scene))
        best = min(best, time.perf_counter() - start)
    return best / len(scenes) * 1e3


def _through_process(process: PlannerProcess, scenes, repeats: int) -> float:
    best = float("inf")
    privileged = process.info.requires_scene
    for _ in range(repeats):
        start = time.perf_counter()
        for scene, agent_input in scenes:
            poses, _ = process.plan(agent_input, scene if privileged else None, 0, scene.token)
            assert not isinstance(poses, str), poses
        best = min(best, time.perf_counter() - start)
    return best / len(scenes) * 1e3


def main() -> None:
    parser = bench_parser(__doc__, "about 21 s")
    parser.add_argument("--split", default="navhard-mini")
    parser.add_argument("--limit", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    files = scene_files(ensure_split(args.split))[: args.limit]
    scenes = [(s, agent_input_from_scene(s)) for s in (load_scene(p) for p in files)]
    print(f"{len(scenes)} scenes of {args.split}; best of {args.repeats}")
    print(f"{'agent':<20}{'in process':>14}{'planner process':>18}{'overhead':>12}{'ratio':>8}")
    for spec in ("constant-velocity", "human"):
        agent = load_agent(spec)
        with PlannerProcess(spec, {}, 30.0, 60.0) as process:
            process.start()
            inside = _in_process(agent, scenes, args.repeats)
            through = _through_process(process, scenes, args.repeats)
        print(f"{spec:<20}{inside:>11.3f} ms{through:>15.3f} ms{through - inside:>9.3f} ms{through / inside:>7.1f}x")
    starts = []
    for _ in range(5):
        start = time.perf_counter()
        with PlannerProcess("constant-velocity", {}, 30.0, 60.0) as process:
            process.start()
        starts.append(time.perf_counter() - start)
    print(f"start (build + initialize) of a constant-velocity planner process: median {1e3 * np.median(starts):.0f} ms")


if __name__ == "__main__":
    main()
