"""``evalkit baselines``: every baseline on one split, resumable, then the merged leaderboard."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import console, error
from evalkit.commands.run import add_backend_options
from evalkit.config import add_run_options

BASELINES = ("human", "pdm-closed", "geowam", "ego-mlp", "constant-velocity", "stop")


def add_parser(sub) -> None:
    p = sub.add_parser("baselines", help="run every baseline on a split (resumable) and print the merged leaderboard")
    add_run_options(p, only=("split", "workers", "limit"))
    p.add_argument("--agents", nargs="+", help=f"a subset (default: {' '.join(BASELINES)})")
    p.add_argument("--out", help="root directory (default runs/baselines-SPLIT); one run directory per agent")
    add_backend_options(p)
    p.set_defaults(func=main)


def main(args) -> int:
    from evalkit.commands.run import run_with_progress
    from evalkit.config import RunConfig
    from evalkit.results.rundir import RunDir
    from evalkit.results.tables import merged_leaderboard
    from evalkit.scenarios.splits import split_config

    try:
        stages = 2 if split_config(args.split).kind == "two_stage" else 1
        configs = [
            RunConfig(agent=a, split=args.split, stages=stages, workers=args.workers, limit=args.limit)
            for a in args.agents or BASELINES
        ]
    except ValueError as exc:
        return error(str(exc))
    root = Path(args.out or f"runs/baselines-{args.split}")
    dirs = []
    for cfg in configs:
        out = root / cfg.agent
        summary = run_with_progress(cfg, out, RunDir.is_run(out), args.backend, args.address)
        if isinstance(summary, int):
            return summary
        console.print(
            f"{cfg.agent}: {summary.definition.label} {100 * summary.score:.1f} ({summary.invalid_scenes} invalid scenes, "
            f"{summary.wall_time_s:.0f} s)"
        )
        dirs.append(out)
    text = merged_leaderboard(dirs, "md")
    (root / "leaderboard.md").write_text(text)
    print(text, end="")
    return 0
