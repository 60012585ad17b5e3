"""Speed of the world simulation, each against a peer measured in the same run.

1. NAVSIM tracker: one batched call for 16 proposals (PDM-Closed's 15 + the agent) vs 16 single-proposal calls.
2. Log generation: our 10 Hz highway-env world (signal-aware IDM/MOBIL, recording) vs highway-env's own
   ``highway-fast-v0`` stepping, both in simulated seconds per wall second.
3. Reactive IDM traffic for one 4 s rollout vs log replay of the same scene.

Run: ``python bench/simulation.py``.
"""

from __future__ import annotations

import time

import gymnasium as gym
import highway_env  # noqa: F401  (registers highway-fast-v0)
import numpy as np
from common import bench_parser  # the script's own folder (bench/) is on sys.path

from evalkit.core.highway.world import run_world
from evalkit.core.tracker import initial_ego_state, simulate_plan
from evalkit.core.traffic import TrafficInput, log_replay, reactive_idm
from evalkit.scenarios.generation import generate_log
from evalkit.scenarios.generators.families import FAMILIES
from evalkit.scenarios.splits import split_config


def best_of(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_tracker():
    rng = np.random.default_rng(0)
    state0 = initial_ego_state([0, 0, 0], [10.0, 0.0], [0.0, 0.0])
    plans = np.stack(
        [
            np.column_stack([np.arange(1, 9) * 5.0 * f, np.linspace(0, d, 8), np.zeros(8)])
            for f, d in zip(rng.uniform(0.5, 1.2, 16), rng.uniform(-2, 2, 16))
        ]
    )
    batched = best_of(lambda: simulate_plan(state0, plans))
    single = best_of(lambda: [simulate_plan(state0, plans[i : i + 1]) for i in range(16)])
    print(
        f"tracker, 16 proposals: batched {batched * 1e3:.1f} ms, one by one {single * 1e3:.1f} ms -> {single / batched:.1f}x"
    )


def bench_world():
    spec = FAMILIES["highway_cruise"](np.random.default_rng(0), "medium", 4.0)
    n_vehicles = len(spec.vehicles) + 1
    ours = best_of(lambda: run_world(spec, 10.0, 0), repeat=3)
    env = gym.make(
        "highway-fast-v0", config={"vehicles_count": n_vehicles, "simulation_frequency": 10, "policy_frequency": 10}
    )
    env.reset(seed=0)

    def peer():
        env.reset(seed=0)
        for _ in range(100):
            env.step(1)

    theirs = best_of(peer, repeat=3)
    print(
        f"log generation, {n_vehicles} vehicles, 10 s at 10 Hz: ours {10.0 / ours:.1f} sim-s/s, "
        f"highway-fast-v0 {10.0 / theirs:.1f} sim-s/s -> ours/theirs {theirs / ours:.2f}x"
    )


def bench_traffic(tmp):
    from pathlib import Path

    from evalkit.scenarios.schema import load_scene

    out = Path(tmp)
    rows = [r for i in range(10) for r in generate_log(split_config("navtest-mini"), i, out)]
    scenes = [load_scene(out / f"{r['token']}.json") for r in rows if r["role"] == "single"]
    inputs, states = [], []
    for s in scenes:
        e = s.ego
        st = simulate_plan(
            initial_ego_state(e.current_pose, e.history_velocity[-1], e.history_acceleration[-1]), e.future_poses[None]
        )[0]
        inputs.append(TrafficInput.from_scene(s))
        states.append(st)
    react = best_of(lambda: [reactive_idm(i, s) for i, s in zip(inputs, states)], repeat=3) / len(scenes)
    replay = best_of(lambda: [log_replay(i, s) for i, s in zip(inputs, states)], repeat=3) / len(scenes)
    agents = np.mean([s.agents.num_agents for s in scenes])
    print(
        f"traffic per 4 s rollout ({agents:.1f} objects): reactive IDM {react * 1e3:.1f} ms, "
        f"log replay {replay * 1e3:.2f} ms -> {react / replay:.0f}x"
    )


if __name__ == "__main__":
    import tempfile

    bench_parser(__doc__, "about 26 s").parse_args()
    bench_tracker()
    bench_world()
    with tempfile.TemporaryDirectory() as tmp:
        bench_traffic(tmp)
