"""How far the production tracker is from the plain NAVSIM implementation, and how far the old one was.

For N random references of every kind in ``tests/core/navsim_reference_tracker.py`` (straight, accelerating, braking
to a stop, stop-and-go, turns, clothoids, S-curves, stationary, +-pi crossings, noise, zig-zags, speed oscillation,
inconsistent headings, offset starts, non-zero initial steering and yaw rates; a third at UTM-sized coordinates),
prints the largest |difference| per state column between ``evalkit.core.tracker.simulate_reference`` (batched) and
the plain implementation, and the same for the tracker as it was before the penalty-matrix fix (the textbook
difference matrix), so the size of the correction is on record.

Run: ``python bench/tracker_fidelity.py [--per-kind 20]``.
"""

from __future__ import annotations

import sys
from pathlib import Path
from unittest import mock

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.core import tracker  # noqa: E402
from evalkit.core.types import StateIndex  # noqa: E402
from tests.core import navsim_reference_tracker as plain  # noqa: E402


def deviation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    d = np.abs(a - b)
    d[..., 2] = np.abs(np.arctan2(np.sin(a[..., 2] - b[..., 2]), np.cos(a[..., 2] - b[..., 2])))
    return d.reshape(-1, d.shape[-1]).max(axis=0)


def main() -> None:
    parser = bench_parser(__doc__, "about 3 s")
    parser.add_argument("--per-kind", type=int, default=20)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    cases = [(k,) + plain.random_case(rng, k) for k in plain.KINDS for _ in range(args.per_kind)]
    states = np.stack([c[1] for c in cases])
    refs = np.stack([c[2] for c in cases])
    oracle = np.stack([plain.simulate(s, r) for _, s, r in cases])
    now = tracker.simulate_reference(states, refs)
    tracker.velocity_fit_operator.cache_clear()  # the fit's operator is built from the penalty once and cached
    with mock.patch.object(tracker, "navsim_penalty_matrix", plain.textbook_difference_matrix):
        before = tracker.simulate_reference(states, refs)
    tracker.velocity_fit_operator.cache_clear()
    names = [i.name.lower() for i in StateIndex]
    print(f"{len(cases)} references ({args.per_kind} of each of {len(plain.KINDS)} kinds)")
    print(f"{'column':22s} {'now vs plain':>14s} {'textbook fit vs plain':>22s}")
    for name, d_now, d_before in zip(names, deviation(now, oracle), deviation(before, oracle)):
        print(f"{name:22s} {d_now:14.3e} {d_before:22.3e}")
    per_kind = {}
    for (kind, _, _), a, b in zip(cases, now, oracle):
        per_kind[kind] = max(per_kind.get(kind, 0.0), float(deviation(a, b)[2:].max()))
    worst = max(per_kind, key=per_kind.get)
    print(f"largest non-position deviation now: {per_kind[worst]:.3e} ({worst})")


if __name__ == "__main__":
    main()
