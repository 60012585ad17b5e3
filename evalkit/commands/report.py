"""``evalkit report``: a self-contained HTML page about one or more runs."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import console, error


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="a self-contained HTML report of one or more runs")
    p.add_argument("dirs", nargs="+", help="run directories (comparable: same split kind and metric version)")
    p.add_argument("--out", help="HTML file (default DIR/report.html of the first run)")
    p.add_argument(
        "--allow-mismatch", action="store_true", help="report runs over different scenes anyway (with a warning)"
    )
    p.add_argument(
        "--stability",
        action="store_true",
        help="add the ranking-stability study (`evalkit stability`; re-scores each run once, then reads RUN/stability.json)",
    )
    p.add_argument("--workers", type=int, default=None, help="processes for --stability's re-scoring")
    p.set_defaults(func=main)


def main(args) -> int:
    from evalkit.analysis.report import build_report
    from evalkit.core.files import atomic_write
    from evalkit.results.tables import scene_coverage

    dirs = [Path(d) for d in args.dirs]
    try:
        notes = scene_coverage(dirs, allow_mismatch=args.allow_mismatch)
        study = None
        if args.stability:
            from evalkit.analysis.stability import stability

            study = stability(dirs, args.workers)
        page = build_report(dirs, notes, study)
    except ValueError as exc:
        return error(str(exc))
    for note in notes:
        console.print(f"[yellow]warning:[/yellow] {note}", soft_wrap=True)
    out = Path(args.out or Path(args.dirs[0]) / "report.html")
    atomic_write(out, page.encode())
    console.print(f"report: {out} ({len(page) // 1024} KB, self-contained)")
    return 0
