"""Calibration report: evalkit's baselines on the curated splits beside NAVSIM's published numbers.

Runs (or reuses, resuming) constant velocity, ego-mlp, pdm-closed, human, stop and GeoWAM on full navhard (two
stages) and navtest (one stage), and prints:

1. per stage and sub-metric, constant velocity's and the Ego MLP's navhard numbers beside NAVSIM's (the GeoWAM
   paper's Table "navhard leaderboard", the GeoWAM paper: NAVSIM's own runs of NAVSIM's agents) and
   the differences; each agent's two-stage EPDMS beside NAVSIM's;
2. every agent's EPDMS on both splits, and whether the order CV < ego-mlp < GeoWAM < pdm-closed holds;
3. per split and sub-metric, the share of scenes (over every agent) where it is below 1: a sub-metric that is 1
   everywhere does no work;
4. the resolution: half the width of the paired 95 % interval of EPDMS between CV and ego-mlp (and between GeoWAM
   checkpoints given with ``--geowam-pair``: two finished runs on one split), in points.

The published numbers are references to compare against, not evalkit results. Run:
``python bench/calibration.py --scale full [--workers 2] [--out runs/calibration] [--markdown ...]`` for the report
the docs print (hours on 2 cores: navhard and navtest are generated first if they are not cached). The default,
``--scale mini``, runs the same report for the four ranked agents on navhard-mini and navtest-mini: a check that it
runs, in about 2 minutes on a cold cache, whose numbers say little (10 groups, 20 frames) and are not NAVSIM's.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.analysis.compare import compare_runs
from evalkit.config import RunConfig
from evalkit.metrics.definition import METRIC_NAMES
from evalkit.results.rundir import RunDir
from evalkit.run.runner import run
from evalkit.scenarios.splits import split_version

# NAVSIM's navhard two-stage numbers for its constant-velocity and ego-status MLP agents, as the GeoWAM paper's
# navhard table prints them (points of 100): per stage the nine sub-metrics, then the two-stage EPDMS.
NAVSIM_NAVHARD = {
    "constant-velocity": {
        "s1": dict(zip(METRIC_NAMES, (88.8, 42.8, 70.6, 99.3, 77.5, 87.3, 78.6, 97.1, 60.4))),
        "s2": dict(zip(METRIC_NAMES, (83.2, 59.1, 76.5, 98.0, 71.3, 81.1, 47.9, 97.1, 61.9))),
        "epdms": 11.4,
    },
    "ego-mlp": {
        "s1": dict(zip(METRIC_NAMES, (93.2, 55.7, 86.6, 99.3, 81.2, 92.2, 83.5, 97.5, 77.7))),
        "s2": dict(zip(METRIC_NAMES, (77.2, 51.9, 74.4, 98.2, 77.1, 75.0, 40.8, 97.8, 79.8))),
        "epdms": 14.1,
    },
}
NAVSIM_GEOWAM_NAVHARD = 36.6
"""The paper's own GeoWAM on navhard (a much larger model trained on nuPlan): a point of reference, not a target."""
AGENTS = ("constant-velocity", "ego-mlp", "geowam", "pdm-closed", "human", "stop")
ORDER = ("constant-velocity", "ego-mlp", "geowam", "pdm-closed")
SPLITS = {"navhard": 2, "navtest": 1}
SCALES = {
    "full": {"navhard": "navhard", "navtest": "navtest"},
    "mini": {"navhard": "navhard-mini", "navtest": "navtest-mini"},
}
"""Which built-in split stands in for each of the report's two splits."""


def ensure_run(out: Path, agent: str, split: str, stages: int, workers: int) -> Path:
    """The finished run of ``agent`` on the built-in split ``split`` under ``out``: reused, resumed or made."""
    directory = out / split / agent
    if (directory / "summary.json").is_file():
        scored_on = RunDir(directory).stale_split(split)
        if scored_on is not None:
            raise SystemExit(
                f"{directory} was scored on {scored_on}, not on the current {split_version(split)}: "
                "move it away (or pass another --out) and rerun"
            )
        return directory
    print(f"running {agent} on {split} ({stages} stage{'s' if stages > 1 else ''}) into {directory}", flush=True)
    run(RunConfig(agent=agent, split=split, stages=stages, workers=workers), directory, resume=directory.exists())
    return directory


def _pts(v) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{100 * v:.1f}"


def navhard_cells(summary, agent: str) -> tuple[list[str], list[float]]:
    """Markdown rows of one agent's navhard cells beside NAVSIM's, and the absolute differences [points]."""
    ref = NAVSIM_NAVHARD[agent]
    rows, diffs = [], []
    for stage, key in (("s1", "stage_one"), ("s2", "stage_two")):
        ours = getattr(summary, key) or {}
        cells = []
        for m in METRIC_NAMES:
            mine = ours.get(m)
            if mine is None or not math.isfinite(mine):
                cells.append(f"{ref[stage][m]:.1f} / - ")
                continue
            diff = 100 * mine - ref[stage][m]
            diffs.append(abs(diff))
            cells.append(f"{ref[stage][m]:.1f} / {100 * mine:.1f} ({diff:+.1f})")
        rows.append(f"| {agent} | {stage.upper()} | " + " | ".join(cells) + " |")
    return rows, diffs


def share_below_one(run_dirs: list[Path]) -> dict[str, float]:
    """Per sub-metric, the share of valid scored scenes (every run together) where its value is below 1."""
    counts = {m: [0, 0] for m in METRIC_NAMES}
    for d in run_dirs:
        for row in RunDir(d).rows():
            if not row["valid"]:
                continue
            for m in METRIC_NAMES:
                v = row.get(m)
                if v is not None and math.isfinite(v):
                    counts[m][0] += v < 1.0
                    counts[m][1] += 1
    return {m: (below / n if n else math.nan) for m, (below, n) in counts.items()}


def family_rows(run_dir: Path, agent: str) -> list[str]:
    """Markdown rows per scene family (of each group's original) of one two-stage run: groups, stage-1 NC and DAC,
    stage-2 DAC and LK (scene means) and the two-stage EPDMS (mean S_g) [points]: where an agent's score comes from."""
    run = RunDir(run_dir)
    groups = run.groups()
    by_family: dict[str, list] = {}
    for g in groups:
        by_family.setdefault(g.scored().family, []).append(g)
    rows = []
    for family, members in sorted(by_family.items()):
        s1 = [r for g in members for r in g.stage_one() if r.valid]
        s2 = [r for g in members for side in g.stage_two_sides() for r in side if r.valid]
        mean = lambda recs, m: _pts(np.mean([r.value(m) for r in recs])) if recs else "-"
        rows.append(
            f"| {agent} | {family} | {len(members)} | {mean(s1, 'nc')} | {mean(s1, 'dac')} | {mean(s2, 'dac')} | "
            f"{mean(s2, 'lk')} | {_pts(np.mean([g.score for g in members]))} |"
        )
    return rows


def main() -> int:
    parser = bench_parser(__doc__, "1 min 51 s (--scale mini)")
    parser.add_argument("--out", default="runs/calibration", help="where the runs go (reused and resumed)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--agents", nargs="+", help=f"default: {' '.join(ORDER)} (mini), every agent (full)")
    parser.add_argument("--splits", nargs="+", default=list(SPLITS), choices=list(SPLITS))
    parser.add_argument(
        "--scale",
        default="mini",
        choices=list(SCALES),
        help="mini (default): navhard-mini and navtest-mini, about 2 min on a cold cache; full: the docs' report",
    )
    parser.add_argument(
        "--geowam-pair",
        nargs=2,
        metavar=("RUN_A", "RUN_B"),
        help="two finished runs of GeoWAM checkpoints on one split, for their resolution",
    )
    parser.add_argument("--markdown", help="also write the report here")
    args = parser.parse_args()
    out = Path(args.out)
    splits = {s: SPLITS[s] for s in args.splits}
    actual = SCALES[args.scale]
    args.agents = args.agents or list(ORDER if args.scale == "mini" else AGENTS)
    runs = {
        (split, agent): ensure_run(out, agent, actual[split], stages, args.workers)
        for split, stages in splits.items()
        for agent in args.agents
    }
    summaries = {key: RunDir(d).summary() for key, d in runs.items()}
    lines = [
        "# Calibration: evalkit's curated splits beside NAVSIM's published numbers",
        "",
        *(
            []
            if args.scale == "full"
            else [
                f"(--scale {args.scale}: " + ", ".join(f"{r} = {actual[r]}" for r in splits) + "; not NAVSIM's sizes)",
                "",
            ]
        ),
        "## navhard, per stage and sub-metric: NAVSIM / evalkit (difference), points",
        "",
        "| agent | stage | " + " | ".join(m.upper() for m in METRIC_NAMES) + " |",
        "|---|---|" + "---|" * len(METRIC_NAMES),
    ]
    verdicts = []
    for agent in NAVSIM_NAVHARD:
        if ("navhard", agent) not in summaries:
            continue
        s = summaries[("navhard", agent)]
        rows, diffs = navhard_cells(s, agent)
        lines += rows
        two = 100 * s.score
        verdicts.append(
            f"- {agent}: two-stage EPDMS NAVSIM {NAVSIM_NAVHARD[agent]['epdms']:.1f}, evalkit {two:.1f} "
            f"({two - NAVSIM_NAVHARD[agent]['epdms']:+.1f}; goal within 5); mean |cell difference| "
            f"{np.mean(diffs):.1f} over {len(diffs)} cells (goal 10); cells more than 10 apart: "
            f"{sum(d > 10 for d in diffs)}"
        )
    lines += [""] + verdicts
    lines += [
        "",
        "## navhard by scene family (where each score comes from), points",
        "",
        "| agent | family | groups | S1 NC | S1 DAC | S2 DAC | S2 LK | two-stage EPDMS |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for agent in NAVSIM_NAVHARD:
        if ("navhard", agent) in runs:
            lines += family_rows(runs[("navhard", agent)], agent)
    lines += [
        "",
        "## Every agent",
        "",
        "| agent | navtest EPDMS | navhard EPDMS | navhard S1 / S2 |",
        "|---|---:|---:|---:|",
    ]
    for agent in args.agents:
        nt, nh = summaries.get(("navtest", agent)), summaries.get(("navhard", agent))
        lines.append(
            f"| {agent} | {_pts(nt and nt.score)} | {_pts(nh and nh.score)} | "
            f"{_pts(nh and nh.stage_one['epdms'])} / {_pts(nh and (nh.stage_two or {}).get('epdms'))} |"
        )
    for split in splits:
        scores = [(summaries[(split, a)].score, a) for a in ORDER if (split, a) in summaries]
        held = [a for _, a in sorted(scores)] == [a for a in ORDER if (split, a) in summaries]
        lines.append(
            f"\n{split}: order {' < '.join(ORDER)} {'holds' if held else 'does NOT hold'} "
            f"({', '.join(f'{a} {100 * v:.1f}' for v, a in scores)})"
        )
    lines += [
        "",
        "## Sub-metrics doing work: share of scenes (all agents) below 1",
        "",
        "| split | " + " | ".join(m.upper() for m in METRIC_NAMES) + " |",
        "|---|" + "---:|" * len(METRIC_NAMES),
    ]
    for split in splits:
        share = share_below_one([d for (s, _), d in runs.items() if s == split])
        lines.append(f"| {split} | " + " | ".join(_pts(share[m]) for m in METRIC_NAMES) + " |")
    lines += ["", "## Resolution (half-width of the paired 95 % interval of EPDMS, points)", ""]
    for split in splits:
        if (split, "constant-velocity") in runs and (split, "ego-mlp") in runs:
            c = compare_runs(runs[(split, "constant-velocity")], runs[(split, "ego-mlp")])
            d = c.headline.test
            lines.append(
                f"- {split}, constant velocity vs ego-mlp over {d.n} {c.unit}s: +-{c.resolution_points():.1f} "
                f"(ego-mlp - CV = {100 * d.mean_delta:+.1f}, 95 % CI {100 * d.ci_low:+.1f} .. {100 * d.ci_high:+.1f})"
            )
    if args.geowam_pair:
        c = compare_runs(Path(args.geowam_pair[0]), Path(args.geowam_pair[1]))
        d = c.headline.test
        lines.append(
            f"- {c.split}, {Path(args.geowam_pair[0]).name} vs {Path(args.geowam_pair[1]).name} over {d.n} {c.unit}s: "
            f"+-{c.resolution_points():.1f} (difference {100 * d.mean_delta:+.1f}, 95 % CI {100 * d.ci_low:+.1f} .. "
            f"{100 * d.ci_high:+.1f})"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.markdown:
        Path(args.markdown).parent.mkdir(parents=True, exist_ok=True)
        Path(args.markdown).write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
