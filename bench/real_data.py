"""Recorded driving, measured: per source of the shared real sample, the scenes imported and the import speed,
then one-stage EPDMS of the baselines on them, and every scene where the logged human fails a multiplier before
the human filter (the human is the reference: a failure of its own is a real infraction or a data limit).

    python bench/real_data.py [--data ../shared/data/real] [--agents human,pdm-closed,...] [--out runs/real-data]

Runs into a private cache (``OUT/cache``) so it never touches the user's splits.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = {"av2": "av2-forecasting", "av2-sensor": "av2-sensor", "commonroad": "commonroad"}
AGENTS = "human,pdm-closed,ego-mlp,constant-velocity,stop,geowam"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default=str(ROOT.parent / "shared" / "data" / "real"))
    parser.add_argument("--agents", default=AGENTS)
    parser.add_argument("--out", default="runs/real-data")
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args()
    out = Path(args.out)
    os.environ["EVALKIT_CACHE"] = str((out / "cache").resolve())

    import pyarrow.parquet as pq

    from evalkit.config import RunConfig
    from evalkit.results.rundir import RunDir
    from evalkit.run.runner import run
    from evalkit.scenarios.imported import ImportOptions, import_split

    print(f"{'source':12s} {'logs':>5s} {'scene files':>11s} {'scored':>6s} {'import s':>8s} {'scenes/s':>8s}")
    splits = {}
    for source, folder in SOURCES.items():
        start = time.perf_counter()
        done = import_split(f"real-{source}", ImportOptions(source), [Path(args.data) / folder])
        wall = time.perf_counter() - start
        splits[source] = f"real-{source}"
        print(
            f"{source:12s} {done['logs']:5d} {done['scenes']:11d} {done['scenes'] // 2:6d} {wall:8.1f} "
            f"{done['scenes'] / wall:8.1f}"
        )
    print()
    header = "| agent | " + " | ".join(f"{s} EPDMS" for s in splits) + " |"
    print(header + "\n|---|" + "---:|" * len(splits))
    failures = []
    for agent in args.agents.split(","):
        cells = []
        for source, split in splits.items():
            run_dir = out / source / agent
            cfg = RunConfig(agent=agent, split=split, stages=1, workers=args.workers)
            summary = RunDir(run_dir).summary() if RunDir(run_dir).finished else run(cfg, run_dir)
            cells.append(
                f"{100 * summary.score:.1f}"
                + (f" ({summary.invalid_scenes} invalid)" if summary.invalid_scenes else "")
            )
            if agent == "human":
                rows = pq.read_table(run_dir / "scores.parquet").to_pylist()
                for row in rows:
                    raw = {m: row.get(f"raw_{m}") for m in ("nc", "dac", "ddc", "tlc")}
                    bad = {m: v for m, v in raw.items() if v is not None and v < 1}
                    if row["role"] == "single" and bad:
                        detail = "; ".join(
                            f"{m} {row.get(f'{m}_detail') or ''} at step {row.get(f'{m}_step')}" for m in bad
                        )
                        failures.append(f"{source} {row['token']}: {detail}")
        print(f"| {agent} | " + " | ".join(cells) + " |")
    print(f"\nscored frames where the logged human fails a multiplier (before the filter): {len(failures)}")
    for line in failures:
        print(" ", line)


if __name__ == "__main__":
    sys.exit(main())
