"""What the sweep's shared camera-frame cache saves: the same GeoWAM run with no cache (the peer), with a cold cache
(it renders and stores) and with the cache another cell filled (a different kernel sigma^2, same scenes), measured
in one process on the same groups. Also checks the cached run's scores are byte-identical to the uncached one's.

Run: ``python bench/frame_cache.py [--split navhard-mini] [--limit 3]``.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.run.runner import RunConfig, run


def main() -> None:
    parser = bench_parser(__doc__, "about 40 s")
    parser.add_argument("--split", default="navhard-mini")
    parser.add_argument("--limit", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        cfg = RunConfig(agent="geowam", split=args.split, limit=args.limit)
        run(RunConfig(agent="geowam", split=args.split, limit=1), root / "warmup")  # split, imports, torch start-up
        timings = {}
        for label, config in (
            ("no cache (peer)", cfg),
            ("cold cache", RunConfig(**{**cfg.__dict__, "frame_cache": str(root / "frames")})),
            (
                "cache filled by another cell",
                RunConfig(**{**cfg.__dict__, "frame_cache": str(root / "frames"), "kernel_sigma_squared_m2": 0.5}),
            ),
        ):
            start = time.perf_counter()
            summary = run(config, root / label.replace(" ", "-"))
            timings[label] = time.perf_counter() - start
            print(f"{label:30s} {timings[label]:6.1f} s  ({summary.scenes} scenes, EPDMS {100 * summary.score:.1f})")
        same = (root / "no-cache-(peer)" / "scores.csv").read_bytes() == (
            root / "cold-cache" / "scores.csv"
        ).read_bytes()
        files = list((root / "frames").glob("*.npz"))
        size_mb = sum(f.stat().st_size for f in files) / 1e6
        print(f"cached run's scores identical to the uncached run's: {same}")
        print(
            f"cache: {len(files)} frames, {size_mb:.0f} MB; a cell reading it takes "
            f"{timings['cache filled by another cell'] / timings['no cache (peer)']:.2f}x the uncached time "
            f"({timings['no cache (peer)'] / timings['cache filled by another cell']:.1f}x faster)"
        )


if __name__ == "__main__":
    main()
