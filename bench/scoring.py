"""Scoring throughput on one core: evalkit's vectorised scorer vs a straightforward per-step, per-object Python
reference of the same checks (``bench/reference_scorer.py``), measured in the same run on the same rollouts.

Per scene it scores the agent (constant velocity) together with PDM-Closed's rollout, plus the human's rollout for
the filter, given every rollout already simulated (ego tracking, traffic and PDM-Closed planning are not timed).

Run: ``python bench/scoring.py [--split navtest] [--limit 200]``.
"""

from __future__ import annotations

import os

for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from evalkit.core.tracker import simulate_plan
from evalkit.core.traffic import TrafficInput, reactive_idm
from evalkit.core.types import Trajectory
from metrics.api import human_metrics, scene_initial_state
from metrics.comfort import history_comfort, history_series
from metrics.context import map_layers, observation_from_traffic
from metrics.epdms import assemble, score_proposals
from metrics.shapes import ego_coords
from metrics.pdm_closed import pdm_closed
from metrics.progress import raw_progress
from metrics.comfort import extended_comfort
from reference_scorer import reference_scores
from scenarios.schema import load_scene
from scenarios.splits import ensure_split, scene_files


def prepare(scene):
    """Everything simulated: the agent's, PDM-Closed's and the human's rollouts with their observations."""
    state0 = scene_initial_state(scene)
    v = scene.ego.history_velocity[-1, 0]
    agent = simulate_plan(state0, Trajectory(np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)])))
    layers = map_layers(scene.map, scene.ego.current_pose)
    obs = observation_from_traffic(reactive_idm(TrafficInput.from_scene(scene), agent), scene.traffic_lights, scene.map)
    pdm = pdm_closed(state0, layers, obs).states
    human = simulate_plan(state0, Trajectory(scene.ego.future_poses))
    human_obs = observation_from_traffic(reactive_idm(TrafficInput.from_scene(scene), human), scene.traffic_lights, scene.map)
    history = history_series(scene.ego.history_pose, scene.ego.history_velocity, scene.ego.history_acceleration)
    return scene.token, layers, obs, np.stack([agent, pdm]), human, human_obs, history


def score_ours(token, layers, obs, batch, human, human_obs, history):
    agent, reference, human_score = score_proposals(np.concatenate([batch, human[None]]), layers, [obs, obs, human_obs], [history, None, None])
    return assemble(token, agent, reference, extended_comfort(batch[0], None, None), human_metrics(human_score))


def score_reference(token, layers, obs, batch, human, human_obs, history):
    progress = raw_progress(ego_coords(batch), layers.centerline)
    hc = history_comfort(batch, history)
    out = []
    for p in range(2):
        values = reference_scores(batch[p], layers, obs)
        out.append((values, progress[p], hc[p].value))
    out.append((reference_scores(human, layers, human_obs), 0.0, 1.0))
    return out


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--split", default="navtest")
    parser.add_argument("--limit", type=int, default=200)
    args = parser.parse_args()
    directory = ensure_split(args.split)
    paths = scene_files(directory)
    scenes = [s for s in (load_scene(p) for p in paths) if s.identity.role.value in ("single", "original")][: args.limit]
    t = time.perf_counter()
    inputs = [prepare(s) for s in scenes]
    print(f"{len(scenes)} scenes of {args.split}; rollouts prepared in {time.perf_counter() - t:.1f} s (not timed below)")

    t = time.perf_counter()
    ours = [score_ours(*i) for i in inputs]
    t_ours = time.perf_counter() - t
    t = time.perf_counter()
    ref = [score_reference(*i) for i in inputs]
    t_ref = time.perf_counter() - t

    mismatches = 0
    for mine, theirs in zip(ours, ref):
        for name, value in theirs[0][0].items():
            mismatches += mine.metrics[name].value != value
    print(f"evalkit scorer:   {len(inputs) / t_ours:8.1f} scenes/s  ({t_ours / len(inputs) * 1e3:.2f} ms/scene)")
    print(f"python reference: {len(inputs) / t_ref:8.1f} scenes/s  ({t_ref / len(inputs) * 1e3:.2f} ms/scene)")
    print(f"speed-up: {t_ref / t_ours:.1f}x; sub-metric disagreements between the two: {mismatches}")


if __name__ == "__main__":
    main()
