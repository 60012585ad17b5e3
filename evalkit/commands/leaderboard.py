"""``evalkit leaderboard``: run directories merged into one ranked table."""

from __future__ import annotations

import sys
from pathlib import Path

from evalkit.commands.common import error


def add_parser(sub) -> None:
    p = sub.add_parser("leaderboard", help="merge run directories into one ranked table")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--format", choices=("md", "latex", "csv"), default="md")
    p.add_argument("--out", help="also write the table to this file")
    p.add_argument(
        "--allow-mismatch", action="store_true", help="rank runs over different scenes anyway (with a warning)"
    )
    p.set_defaults(func=main)


def main(args) -> int:
    from evalkit.results.tables import merged_leaderboard, scene_coverage

    dirs = [Path(d) for d in args.dirs]
    try:
        notes = scene_coverage(dirs, allow_mismatch=args.allow_mismatch)
        text = merged_leaderboard(dirs, args.format)
    except ValueError as exc:
        return error(str(exc))
    for note in notes:
        print(f"warning: {note}", file=sys.stderr)  # stdout stays the table alone (it is often redirected)
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0
