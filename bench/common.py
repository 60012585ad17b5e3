"""What the side-by-side benchmarks share: their command line (each says how long its default run takes), the
best-of-N timer and the constant-velocity ego rollout they feed the traffic and PDM-Closed with."""

from __future__ import annotations

import argparse
import time

import numpy as np

from evalkit.core.tracker import simulate_plan
from evalkit.core.types import Trajectory
from evalkit.metrics.api import scene_initial_state


def bench_parser(doc: str, default_run: str) -> argparse.ArgumentParser:
    """The script's parser: its docstring's first paragraph, and how long its default run took on a cold cache
    (``default_run``, measured on the 2-core development machine)."""
    return argparse.ArgumentParser(
        description=doc.split("\n\n")[0],
        epilog=f"The default run takes {default_run} on a cold cache (2-core development machine, 2026-12-22).",
    )


def best_ms(fn, inputs, repeats: int) -> float:
    """Milliseconds per ``fn(*i)`` over ``inputs``, the best of ``repeats`` passes (the least disturbed)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        for i in inputs:
            fn(*i)
        best = min(best, time.perf_counter() - start)
    return best / len(inputs) * 1e3


def constant_velocity_states(scene) -> tuple[np.ndarray, np.ndarray]:
    """(initial state (11,), simulated states (41, 11)) of an ego holding its current speed straight ahead."""
    state0 = scene_initial_state(scene)
    v = scene.ego.history_velocity[-1, 0]
    plan = np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)])
    return state0, simulate_plan(state0, Trajectory(plan))
