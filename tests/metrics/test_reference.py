"""The vectorised scorer and the plain-loop reference (bench/reference_scorer.py) agree on generated scenes."""

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from reference_scorer import reference_scores  # noqa: E402

from evalkit.core.tracker import simulate_plan  # noqa: E402
from evalkit.core.traffic import TrafficInput, reactive_idm  # noqa: E402
from evalkit.core.types import Trajectory  # noqa: E402
from evalkit.metrics.api import scene_initial_state  # noqa: E402
from evalkit.metrics.context import map_layers, observation_from_traffic  # noqa: E402
from evalkit.metrics.epdms import score_proposals  # noqa: E402
from evalkit.scenarios.schema import load_scene  # noqa: E402


def test_vectorised_and_reference_scorers_agree(generated_dir, generated_rows):
    rng = np.random.default_rng(0)
    checked = 0
    for row in generated_rows:
        scene = load_scene(generated_dir / f"{row['token']}.json")
        layers = map_layers(scene.map, scene.ego.current_pose)
        v = scene.ego.history_velocity[-1, 0]
        plans = [
            scene.ego.future_poses,
            np.column_stack([v * 0.5 * np.arange(1, 9), np.zeros(8), np.zeros(8)]),
            np.column_stack([v * 0.5 * np.arange(1, 9), np.linspace(0.3, rng.uniform(-4, 4), 8), np.zeros(8)]),
        ]
        for plan in plans:
            states = simulate_plan(scene_initial_state(scene), Trajectory(plan))
            obs = observation_from_traffic(
                reactive_idm(TrafficInput.from_scene(scene), states), scene.traffic_lights, scene.map
            )
            ours = score_proposals(states[None], layers, obs, None)[0].metrics
            theirs = reference_scores(states, layers, obs)
            assert {m: ours[m].value for m in theirs} == theirs, (row["token"], row["family"])
            checked += 1
    assert checked >= 60


def test_batched_pdm_closed_plans_exactly_as_one_idm_loop_per_proposal(generated_dir, generated_rows):
    """``bench/pdm_closed_baseline.py`` is PDM-Closed as it was: 15 separate IDM loops, every object projected onto
    every path segment. The batched, windowed planner must give the same 15 proposals to the last bit (the tracker
    differs, within the tracker-fidelity tolerance)."""
    import pdm_closed_baseline

    from evalkit.metrics.pdm_closed import pdm_closed

    checked = with_objects = 0
    for row in generated_rows:
        scene = load_scene(generated_dir / f"{row['token']}.json")
        state0 = scene_initial_state(scene)
        states = simulate_plan(state0, Trajectory(scene.ego.future_poses))
        obs = observation_from_traffic(
            reactive_idm(TrafficInput.from_scene(scene), states), scene.traffic_lights, scene.map
        )
        layers = map_layers(scene.map, scene.ego.current_pose)
        old, new = pdm_closed_baseline.pdm_closed(state0, layers, obs), pdm_closed(state0, layers, obs)
        assert np.array_equal(old.proposals, new.proposals) and old.index == new.index, row["token"]
        assert np.abs(old.states - new.states).max() < 1e-8
        checked += 1
        with_objects += len(obs.ids) > 0
    assert checked >= 20 and with_objects >= 10
