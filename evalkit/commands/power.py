"""``evalkit power``: how many groups x retrained seeds an ablation needs to resolve a difference."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import error


def _ints(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise ValueError(f"expected a comma-separated list of positive integers, found {text!r}")
    return values


def _delta(text: str):
    from evalkit.analysis.power import RetrainDelta

    try:
        delta, groups = text.split("@")
        return RetrainDelta(float(delta), int(groups), f"given: {text}")
    except ValueError:
        raise ValueError(f"--retrain-delta {text!r}: expected DELTA@GROUPS, e.g. 3.2@20") from None


def add_parser(sub) -> None:
    p = sub.add_parser(
        "power",
        help="the smallest difference an ablation of G groups x S retrained seeds resolves, "
        "from the spread of existing runs",
    )
    p.add_argument(
        "--pair",
        nargs=2,
        action="append",
        default=[],
        metavar=("A", "B"),
        help="two runs of any two checkpoints on the same groups (the per-group paired spread)",
    )
    p.add_argument(
        "--retrain",
        nargs=2,
        action="append",
        default=[],
        metavar=("A", "B"),
        help="two runs of one variant trained twice (both spreads)",
    )
    p.add_argument(
        "--sweep",
        action="append",
        default=[],
        metavar="DIR",
        help="a finished sweep: every two of its cells that differ only in agent_params.seed count as --retrain",
    )
    p.add_argument(
        "--retrain-delta",
        action="append",
        default=[],
        metavar="DELTA@GROUPS",
        help="a recorded mean difference [points] between two trainings of one variant over GROUPS groups",
    )
    p.add_argument(
        "--sigma-seed",
        type=float,
        help="assume this retraining SD [points] instead of the estimate "
        "(a sensitivity check: a handful of retrain differences pins it down poorly)",
    )
    p.add_argument("--effect", type=float, default=3.0, help="the difference to resolve [EPDMS points] (default 3)")
    p.add_argument("--groups", default="20,100,225")
    p.add_argument("--seeds", default="1,2,3,5")
    p.add_argument("--power", type=float, default=0.8)
    p.add_argument("--alpha", type=float, default=0.05)
    p.add_argument("--out", metavar="FILE", help="also write the estimate and the table as JSON")
    p.set_defaults(func=main)


def main(args) -> int:
    import json

    from evalkit.analysis.power import PowerError, estimate, power_table, retrain_pairs_from_sweep, to_markdown
    from evalkit.core.files import atomic_write
    from evalkit.results.rundir import RunDirError

    try:
        groups, seeds = _ints(args.groups), _ints(args.seeds)
        deltas = [_delta(t) for t in args.retrain_delta]
        if not 0 < args.power < 1 or not 0 < args.alpha < 1:
            raise ValueError(f"--power {args.power} / --alpha {args.alpha}: expected numbers between 0 and 1")
        if args.sigma_seed is not None and args.sigma_seed < 0:
            raise ValueError(f"--sigma-seed {args.sigma_seed}: expected a standard deviation >= 0")
        retrains = [tuple(map(Path, p)) for p in args.retrain]
        for sweep_dir in args.sweep:
            retrains += retrain_pairs_from_sweep(Path(sweep_dir))
        est = estimate([tuple(map(Path, p)) for p in args.pair], retrains, deltas, sigma_seed=args.sigma_seed)
    except (PowerError, RunDirError, ValueError) as exc:
        return error(f"power: {exc}")
    table = power_table(est, groups, seeds, args.effect, args.alpha, args.power)
    if args.out:
        atomic_write(Path(args.out), (json.dumps({"estimate": est, "table": table}, indent=1) + "\n").encode())
    print(to_markdown(est, table), end="")
    return 0
