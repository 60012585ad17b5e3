"""Cost of a closed-loop drive against its peer, a two-stage group, measured in the same run on the same groups.

For each agent, every group of the split is played in-process (no planner process, one core) twice: as a two-stage
NAVSIM group (``evalkit/PseudoSim-v0``: stage 1 and every follow-up) and as one 15 s closed-loop drive at 2 Hz
(``evalkit/ClosedLoop-v0``: 30 plans, 4 windows scored). The drive is timed warm (the scene's regenerated world and
PDM-Closed's reference drive already in ``$EVALKIT_CACHE``, as for every run after a split's first) and cold (both
made in the timed call, as in a split's first run). The target is about 4x a two-stage group.

Run: ``python bench/closed_loop.py [--split navhard-mini] [--groups 10] [--agents constant-velocity pdm-closed]``.
"""

from __future__ import annotations

import os
import tempfile
import time

from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.agents.base import call_agent
from evalkit.agents.registry import resolve_agent


def play(env, agent, gid: str) -> int:
    """One episode; returns the planner calls."""
    obs, info = env.reset(options={"token": gid})
    done, calls = bool(info.get("terminated")), 0
    while not done:
        scene = env.current_scene()
        obs, _, done, _, info = env.step(call_agent(agent, env.agent_input(), scene).poses)
        calls += 1
    return calls


def main() -> None:
    parser = bench_parser(__doc__, "about 2 min (115 s)")
    parser.add_argument("--split", default="navhard-mini")
    parser.add_argument("--groups", type=int, default=10)
    parser.add_argument("--agents", nargs="+", default=["constant-velocity", "pdm-closed"])
    args = parser.parse_args()
    from evalkit.scenarios.splits import ensure_split
    from evalkit.sim.closed_loop_env import ClosedLoopEnv
    from evalkit.sim.env import PseudoSimEnv

    split_dir = ensure_split(args.split)
    pseudo = PseudoSimEnv(args.split, 2, split_dir=str(split_dir))
    ids = pseudo.group_ids()[: args.groups]
    print(f"{args.split}, {len(ids)} groups, one core, in-process")
    print(
        f"{'agent':<20}{'two-stage [s/group]':>22}{'calls':>7}{'drive warm [s]':>16}{'cold [s]':>10}{'calls':>7}"
        f"{'warm / two-stage':>18}{'cold / two-stage':>18}"
    )
    for name in args.agents:
        agent = resolve_agent(name)
        if hasattr(agent, "initialize"):
            agent.initialize()
        t = time.perf_counter()
        pseudo_calls = sum(play(pseudo, agent, g) for g in ids)
        t_pseudo = (time.perf_counter() - t) / len(ids)
        with tempfile.TemporaryDirectory() as cache:
            os.environ["EVALKIT_CACHE"] = cache
            closed = ClosedLoopEnv(args.split, split_dir=str(split_dir))
            t = time.perf_counter()
            for g in ids:
                play(closed, agent, g)
            t_cold = (time.perf_counter() - t) / len(ids)
            t = time.perf_counter()
            closed_calls = sum(play(closed, agent, g) for g in ids)
            t_warm = (time.perf_counter() - t) / len(ids)
        print(
            f"{name:<20}{t_pseudo:>22.2f}{pseudo_calls / len(ids):>7.1f}{t_warm:>16.2f}{t_cold:>10.2f}"
            f"{closed_calls / len(ids):>7.1f}{t_warm / t_pseudo:>18.2f}{t_cold / t_pseudo:>18.2f}"
        )


if __name__ == "__main__":
    main()
