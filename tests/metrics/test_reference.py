"""The vectorised scorer and the plain-loop reference (bench/reference_scorer.py) agree on generated scenes."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from reference_scorer import reference_scores  # noqa: E402

from evalkit.core.tracker import simulate_plan  # noqa: E402
from evalkit.core.traffic import TrafficInput, reactive_idm  # noqa: E402
from evalkit.core.types import Trajectory  # noqa: E402
from metrics.api import scene_initial_state  # noqa: E402
from metrics.context import map_layers, observation_from_traffic  # noqa: E402
from metrics.epdms import score_proposals  # noqa: E402
from scenarios.schema import load_scene  # noqa: E402


def test_vectorised_and_reference_scorers_agree(generated_dir, generated_rows):
    rng = np.random.default_rng(0)
    checked = 0
    for row in generated_rows:
        scene = load_scene(generated_dir / f"{row['token']}.json")
        layers = map_layers(scene.map, scene.ego.current_pose)
        v = scene.ego.history_velocity[-1, 0]
        plans = [scene.ego.future_poses,
                 np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)]),
                 np.column_stack([v * 0.5 * np.arange(1, 9), np.linspace(0.3, rng.uniform(-4, 4), 8), np.zeros(8)])]
        for plan in plans:
            states = simulate_plan(scene_initial_state(scene), Trajectory(plan))
            obs = observation_from_traffic(reactive_idm(TrafficInput.from_scene(scene), states), scene.traffic_lights, scene.map)
            ours = score_proposals(states[None], layers, obs, None)[0].metrics
            theirs = reference_scores(states, layers, obs)
            assert {m: ours[m].value for m in theirs} == theirs, (row["token"], row["family"])
            checked += 1
    assert checked >= 60
