"""Tracker speed: :mod:`evalkit.core.tracker` against the tracker as it was before (``bench/tracker_baseline.py``),
on the same references in the same run, at batch 1, 2, 16 and 64 (PDM-Closed simulates 15 proposals and the agent 1).

References are drawn from every kind of ``tests/core/navsim_reference_tracker.py`` (turns, S-curves, stops,
noise, UTM-sized coordinates, ...). Printed per batch size: ms per call for both, the ratio (``N.Nx``), and the
largest |difference| of the two in any state column (the fidelity test holds both to NAVSIM's plain tracker).

Run: ``python bench/tracker.py [--calls 40]``.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import tracker_baseline  # noqa: E402
from common import bench_parser, best_ms  # noqa: E402

from evalkit.core import tracker  # noqa: E402
from tests.core import navsim_reference_tracker as plain  # noqa: E402


def main() -> None:
    parser = bench_parser(__doc__, "about 33 s")
    parser.add_argument("--calls", type=int, default=40, help="calls per batch size")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    print(f"{'batch':>5} {'baseline':>12} {'now':>10} {'ratio':>7} {'max |diff|':>11}")
    for batch in (1, 2, 16, 64):
        batches = []
        for _ in range(args.calls):
            cases = [plain.random_case(rng, plain.KINDS[int(rng.integers(len(plain.KINDS)))]) for _ in range(batch)]
            batches.append((np.stack([c[0] for c in cases]), np.stack([c[1] for c in cases])))
        base = best_ms(tracker_baseline.simulate_reference, batches, args.repeats)
        now = best_ms(tracker.simulate_reference, batches, args.repeats)
        diff = max(
            float(np.abs(tracker.simulate_reference(s, r) - tracker_baseline.simulate_reference(s, r)).max())
            for s, r in batches[:5]
        )
        print(f"{batch:>5} {base:>9.2f} ms {now:>7.2f} ms {base / now:>6.1f}x {diff:>11.2e}")


if __name__ == "__main__":
    main()
