"""``evalkit score``: precomputed trajectories (an evalkit submission, or NAVSIM's pickle) scored like a run."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import console, error
from evalkit.commands.run import add_backend_options, execute
from evalkit.config import add_run_options, config_from_args

OPTIONS = (
    "split",
    "stages",
    "traffic",
    "mode",
    "human_filter",
    "workers",
    "limit",
    "record",
    "kernel_sigma_squared_m2",
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "score", help="score precomputed trajectories (evalkit submission JSON/parquet, or NAVSIM's pickle)"
    )
    p.add_argument("--trajectories", required=True, help="submission file (see agents/submission.py)")
    p.add_argument("--trust-pickle", action="store_true", help="allow reading a NAVSIM submission.pkl (runs code)")
    p.add_argument("--label", help="method name in the leaderboard")
    add_run_options(p, only=OPTIONS, mode=("navsim",))  # exact mode needs a planner, not fixed trajectories
    p.add_argument("--out", help="output directory (default: runs/submission-SPLIT-sSTAGES-CONFIGHASH)")
    p.add_argument("--resume", action="store_true")
    add_backend_options(p)
    p.set_defaults(func=main)


def planned_tokens(cfg) -> list[str]:
    """Every scene a run of ``cfg`` plans, in order."""
    from evalkit.commands.common import ensure_split
    from evalkit.sim.protocol import load_groups

    groups = load_groups(ensure_split(cfg.split), cfg.stages)
    return [t for g in groups[: cfg.limit] for t in g.order]


def main(args) -> int:
    from evalkit.agents.submission import SubmissionError, coverage, read_submission

    params = {"path": str(Path(args.trajectories).resolve()), "trust_pickle": args.trust_pickle}
    if args.label:
        params["label"] = args.label
    try:
        cfg = config_from_args(args, agent="submission", agent_params=params)
        submission = read_submission(params["path"], args.trust_pickle)
    except (SubmissionError, ValueError) as exc:
        return error(str(exc))
    if submission.split is not None and submission.split != cfg.split:
        return error(
            f"{args.trajectories}: made for split {submission.split!r}, not {cfg.split!r} "
            f"(score it with --split {submission.split})"
        )
    matched = coverage(submission, planned_tokens(cfg))
    if not matched["matched"]:
        return error(
            f"{args.trajectories}: none of its {matched['trajectories']} trajectories is for a scene this run "
            f"plans on {cfg.split} (e.g. {', '.join(matched['unknown_examples']) or 'none'}); wrong split?"
        )
    if matched["unknown"]:
        console.print(
            f"[yellow]warning:[/yellow] {matched['unknown']} trajectories are for no scene this run plans "
            f"(ignored; e.g. {', '.join(matched['unknown_examples'])})",
            soft_wrap=True,
        )
    if matched["missing"]:
        console.print(
            f"[yellow]warning:[/yellow] {matched['missing']} planned scenes have no trajectory (scored as invalid; "
            f"e.g. {', '.join(matched['missing_examples'])})",
            soft_wrap=True,
        )
    return execute(
        cfg,
        Path(args.out) if args.out else None,
        args.resume,
        args.backend,
        args.address,
        summary_extra={"submission": matched},
    )
