"""The public scoring API: score a plan (or an already simulated rollout) on a scene, no agent or environment.

Frames and units: world frame (right-handed, z-up, metres, radians) as in :mod:`evalkit.core.frames`; planned poses
are rear-axle poses in the ego frame of the scene's current pose (x forward, y left); simulated states are
(41, 11) arrays in the layout of :class:`evalkit.core.types.StateIndex` at t = 0, 0.1, ..., 4.0 s.

* :func:`score_plan` - 8 planned poses at 0.5 s (a :class:`~evalkit.core.types.Trajectory` or an (8, 3) array):
  evalkit simulates the ego with NAVSIM's tracker, the traffic (reactive IDM or log replay), PDM-Closed and the
  human, then scores.
* :func:`score_rollout` - your own simulated ego states plus the background objects' boxes over the same 41 steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.scene import Scene, SceneRole
from evalkit.core.tracker import initial_ego_state, simulate_plan
from evalkit.core.traffic import TrafficFrames, TrafficInput, simulate_traffic
from evalkit.core.types import STATE_SIZE, Trajectory, TrajectoryError
from metrics.comfort import extended_comfort, history_series
from metrics.context import map_layers, observation_from_traffic
from metrics.epdms import ProposalScore, SceneScore, assemble, score_proposals
from metrics.progress import normalised_progress
from metrics.pdm_closed import pdm_closed

REAL_ROLES = (SceneRole.SINGLE, SceneRole.ORIGINAL, SceneRole.PREVIOUS)


@dataclass(frozen=True)
class ScoringOptions:
    traffic: str = "reactive"
    """"reactive" (IDM vehicles react to the simulated ego; navhard's policy) or "log" (replay)."""
    human_filter: bool | None = None
    """NAVSIM's false-positive filter; None applies it to real (logged) scenes only, as NAVSIM does."""
    reference: bool = True
    """Score PDM-Closed for EP's normaliser; without it EP is normalised by the agent alone."""


def scene_initial_state(scene: Scene) -> np.ndarray:
    ego = scene.ego
    return initial_ego_state(ego.current_pose, ego.history_velocity[-1], ego.history_acceleration[-1])


def _check_states(states: np.ndarray, what: str) -> np.ndarray:
    states = np.asarray(states, dtype=np.float64)
    if states.shape != (C.NUM_SIM_STATES, STATE_SIZE):
        raise TrajectoryError(f"{what}: expected shape ({C.NUM_SIM_STATES}, {STATE_SIZE}) simulated states, got {states.shape}")
    if not np.all(np.isfinite(states)):
        raise TrajectoryError(f"{what}: non-finite values")
    return states


def human_rollout(scene: Scene, policy: str):
    """The logged expert's 8 poses simulated like any plan, and the observation of the traffic reacting to it."""
    states = simulate_plan(scene_initial_state(scene), Trajectory(scene.ego.future_poses))
    frames = simulate_traffic(TrafficInput.from_scene(scene), states, policy)
    return states, observation_from_traffic(frames, scene.traffic_lights, scene.map)


def human_metrics(human: ProposalScore) -> dict:
    """The human is scored alone, without history: its EP is normalised by itself (so 1) and its HC is 1."""
    return dict(human.metrics, ep=normalised_progress(human.progress_m, [(human.progress_m, human.multiplier_product)]))


def score_rollout(scene: Scene, ego_states: np.ndarray, frames: TrafficFrames, options: ScoringOptions = ScoringOptions(),
                  previous_states: np.ndarray | None = None, previous_offset_s: float | None = None) -> SceneScore:
    """Score simulated ego states (41, 11) among background objects ``frames`` (41 steps) on ``scene``.

    ``previous_states`` are the simulated states of the plan made ``previous_offset_s`` (about 0.5 s) earlier,
    for EC; without them EC is invalid (NaN) and drops out of the score's weights.
    """
    ego_states = _check_states(ego_states, "ego_states")
    if frames.x.shape[1] != C.NUM_SIM_STATES:
        raise ValueError(f"frames: expected {C.NUM_SIM_STATES} steps of object boxes, got {frames.x.shape[1]}")
    layers = map_layers(scene.map, scene.ego.current_pose)
    obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
    history = history_series(scene.ego.history_pose, scene.ego.history_velocity, scene.ego.history_acceleration)
    rows, observations, histories = [ego_states], [obs], [history]
    if options.reference:  # PDM-Closed plans in the traffic that reacted to the agent (a NAVSIM quirk)
        rows.append(pdm_closed(scene_initial_state(scene), layers, obs).states)
        observations.append(obs)
        histories.append(None)  # only its multipliers and progress matter
    use_filter = options.human_filter if options.human_filter is not None else scene.identity.role in REAL_ROLES
    if use_filter:
        human_states, human_obs = human_rollout(scene, options.traffic)
        rows.append(human_states)
        observations.append(human_obs)
        histories.append(None)
    scored = score_proposals(np.stack(rows), layers, observations, histories)
    reference = scored[1] if options.reference else None
    human = human_metrics(scored[-1]) if use_filter else None
    ec = extended_comfort(ego_states, previous_states, previous_offset_s)
    return assemble(scene.token, scored[0], reference, ec, human)


def score_plan(scene: Scene, plan: Trajectory | np.ndarray, options: ScoringOptions = ScoringOptions(),
               previous_states: np.ndarray | None = None, previous_offset_s: float | None = None) -> tuple[SceneScore, np.ndarray]:
    """Simulate and score 8 planned rear-axle poses (ego frame, 0.5 s apart). Returns the score and the simulated
    ego states (41, 11), which the caller keeps for the next frame's EC."""
    trajectory = plan if isinstance(plan, Trajectory) else Trajectory(plan)
    states = simulate_plan(scene_initial_state(scene), trajectory)
    frames = simulate_traffic(TrafficInput.from_scene(scene), states, options.traffic)
    return score_rollout(scene, states, frames, options, previous_states, previous_offset_s), states
