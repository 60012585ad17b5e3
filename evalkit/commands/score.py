"""``evalkit score``: precomputed trajectories (an evalkit submission, or NAVSIM's pickle) scored like a run."""

from __future__ import annotations

from pathlib import Path

from evalkit.commands.common import error
from evalkit.commands.run import add_backend_options, execute
from evalkit.config import add_run_options, config_from_args

OPTIONS = ("split", "stages", "traffic", "mode", "human_filter", "workers", "limit", "record", "kernel_sigma_squared_m2")


def add_parser(sub) -> None:
    p = sub.add_parser("score", help="score precomputed trajectories (evalkit submission JSON/parquet, or NAVSIM's pickle)")
    p.add_argument("--trajectories", required=True, help="submission file (see agents/submission.py)")
    p.add_argument("--trust-pickle", action="store_true", help="allow reading a NAVSIM submission.pkl (runs code)")
    p.add_argument("--label", help="method name in the leaderboard")
    add_run_options(p, only=OPTIONS, mode=("navsim",))  # exact mode needs a planner, not fixed trajectories
    p.add_argument("--out", help="output directory (default: runs/submission-SPLIT-sSTAGES-CONFIGHASH)")
    p.add_argument("--resume", action="store_true")
    add_backend_options(p)
    p.set_defaults(func=main)


def main(args) -> int:
    params = {"path": str(Path(args.trajectories).resolve()), "trust_pickle": args.trust_pickle}
    if args.label:
        params["label"] = args.label
    try:
        cfg = config_from_args(args, agent="submission", agent_params=params)
    except ValueError as exc:
        return error(str(exc))
    return execute(cfg, Path(args.out) if args.out else None, args.resume, args.backend, args.address)
