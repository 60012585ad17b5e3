"""``evalkit compare BASE NEW``: a paired comparison of two runs, and a regression gate for a planner's CI."""

from __future__ import annotations

from pathlib import Path

from rich.console import Console
from rich.table import Table

from evalkit.commands.common import console, error
from evalkit.metrics.definition import definition


def add_parser(sub) -> None:
    p = sub.add_parser(
        "compare", help="paired comparison of two runs with bootstrap intervals; a regression gate for CI"
    )
    p.add_argument("base", help="run directory of the reference (e.g. the main branch's planner)")
    p.add_argument("new", help="run directory of the candidate")
    p.add_argument(
        "--fail-if-drop",
        type=float,
        metavar="POINTS",
        help="exit 1 when the score (EPDMS or PDMS) fell by more than POINTS (x 100) and the 95%% interval lies below zero",
    )
    p.add_argument("--format", choices=("table", "md", "json"), default="table", help="what to print")
    p.add_argument("--markdown", metavar="FILE", help="also write the markdown report")
    p.add_argument("--json", metavar="FILE", help="also write every number as JSON")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case: the gate)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap / permutation seed (same seed, same intervals)")
    p.add_argument("--resamples", type=int, default=10_000)
    p.add_argument(
        "--allow-mismatch", action="store_true", help="compare runs of different splits or metric versions anyway"
    )
    p.set_defaults(func=main)


def main(args) -> int:
    """Paired comparison of two runs; exit 1 when the --fail-if-drop gate trips (a planner's CI check)."""
    from evalkit.analysis.compare import CompareError, compare_runs, table_rows, to_junit, to_markdown
    from evalkit.core.files import atomic_write

    try:
        result = compare_runs(
            Path(args.base),
            Path(args.new),
            seed=args.seed,
            resamples=args.resamples,
            allow_mismatch=args.allow_mismatch,
        )
        if args.fail_if_drop is not None:
            result = result.with_gate(args.fail_if_drop)
    except CompareError as exc:
        return error(str(exc))
    for path, text in ((args.markdown, to_markdown), (args.json, lambda c: c.to_json()), (args.junit, to_junit)):
        if path:
            atomic_write(Path(path), text(result).encode())
    if args.format == "md":
        print(to_markdown(result), end="")
    elif args.format == "json":
        print(result.to_json(), end="")
    else:
        for note in result.notes:
            console.print(f"[yellow]note:[/yellow] {note}", soft_wrap=True)
        from rich import box

        console.print(
            f"{result.new_agent} vs {result.base_agent} on {result.split}: {result.shared} paired {result.unit}s "
            "(points; bootstrap 95% CI)",
            soft_wrap=True,
        )
        table = Table(box=box.SIMPLE_HEAD)
        for k, name in enumerate(["metric", "BASE", "NEW", "delta", "95% CI", "p sign", "p perm", "+/-"]):
            table.add_column(name, justify="left" if k == 0 else "right", no_wrap=True)
        for row in table_rows(result):
            table.add_row(*row)
        Console(width=max(console.width, 110)).print(table)  # 80 columns would truncate the intervals
        label = definition(result.metric).label
        console.print(
            f"resolution: {label} interval ±{result.resolution_points():.1f} points; smaller changes are noise "
            f"on these {result.shared} {result.unit}s",
            soft_wrap=True,
        )
        worse = [f for f in result.flips if f.new < f.base]
        console.print(
            f"{len(result.flips)} multiplier flips ({len(worse)} for the worse)"
            + (
                ": " + ", ".join(f"{f.token} {f.metric.upper()} {f.base:g}->{f.new:g}" for f in worse[:5])
                if worse
                else ""
            ),
            soft_wrap=True,
        )
        if result.changed:
            console.print(
                "changed most: "
                + ", ".join(f"{s.token} {100 * s.base:.0f}->{100 * s.new:.0f}" for s in result.changed[:5]),
                soft_wrap=True,
            )
    if result.gate:
        colour = "red" if result.gate["tripped"] else "green"
        console.print(
            f"[{colour}]regression gate {'FAILED' if result.gate['tripped'] else 'passed'}:[/{colour}] {result.gate['message']}",
            soft_wrap=True,
        )
        return 1 if result.gate["tripped"] else 0
    return 0
