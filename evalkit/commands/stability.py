"""``evalkit stability RUN...``: how fragile a leaderboard is under metric settings and scene resampling."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import error


def add_parser(sub) -> None:
    p = sub.add_parser(
        "stability",
        help="re-score runs under perturbed metric settings (TTC horizon, LK threshold, EP rule, "
        "human filter, kernel) and resampled scenes: P(order flips) per pair, Kendall tau",
    )
    p.add_argument("dirs", nargs="+", help="run directories of one split (NAVSIM mode, EPDMS)")
    p.add_argument("--workers", type=int, default=None, help="processes for the re-scoring (default: up to 2)")
    p.add_argument("--limit", type=int, default=None, help="only the first N groups of each run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resamples", type=int, default=1000)
    p.add_argument("--out", metavar="FILE", help="also write the study as JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    import json

    from evalkit.analysis.stability import StabilityError, stability, to_markdown
    from evalkit.core.files import atomic_write
    from evalkit.results.rundir import RunDirError

    if len(args.dirs) < 2:
        return error("stability: expected at least two runs to rank")
    try:
        study = stability([Path(d) for d in args.dirs], args.workers, args.seed, args.resamples, args.limit)
    except (StabilityError, RunDirError) as exc:
        return error(str(exc))
    if args.out:
        atomic_write(Path(args.out), (json.dumps(study, indent=1) + "\n").encode())
    print(to_markdown(study), end="")
    return 0
