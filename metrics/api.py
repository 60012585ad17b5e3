"""The public scoring API: score a plan, or rollouts you simulated yourself, on a scene; no agent or environment.

**Frames and units.** Everything is in the evalkit *world* frame (right-handed, z-up: x east, y north, heading
counter-clockwise from +x; metres, seconds, radians; :mod:`evalkit.core.frames`), except where a name says *ego
frame*: the rear-axle frame of the scene's current ego pose (x forward, y left). Simulated states are (41, 11)
arrays at t = 0.0, 0.1, ..., 4.0 s in the layout of :class:`evalkit.core.types.StateIndex` (rear axle: x, y [m],
heading [rad], vx, vy [m/s] and ax, ay [m/s^2] in the ego body frame, steering angle [rad], steering rate [rad/s],
yaw rate [rad/s], yaw acceleration [rad/s^2]).

**Entry points**

* :func:`score_plan` - 8 planned rear-axle poses (ego frame, t = 0.5 ... 4.0 s): evalkit simulates the ego with
  NAVSIM's tracker, the traffic (reactive IDM or log replay), PDM-Closed and the human, then scores.
* :func:`score_rollout` - your own simulated ego states among your own object boxes (or traffic evalkit simulates);
  optionally also your states for the reference planner (PDM-Closed's slot, EP's normaliser) and for the human (the
  false-positive filter), your past states for HC, and PDM-Closed's centreline, so nothing is re-derived behind
  your back.
* :func:`build_scene`, :func:`object_tracks`, :func:`object_frames` - a :class:`~evalkit.core.scene.Scene` and its
  objects from plain arrays (your own logs, a NAVSIM-style metric cache). Maps are
  :class:`~evalkit.core.scene.Lane` (centreline + width, or a polygon of its own) and
  :class:`~evalkit.core.scene.MapPolygon` (roadblock, intersection, car park) values; traffic lights are
  :class:`~evalkit.core.scene.TrafficLight` values at 2 Hz (12 samples, -1.5 ... 4.0 s) or 10 Hz (56 samples).

**What each input means for the metrics** (``docs/spec.md``): lanes and connectors give MULTIPLE_LANES and
ONCOMING (DDC); roadblock, intersection and car-park polygons give DAC (connectors alone are not drivable); the
on-route connectors whose light is red are TLC's polygons, at every step; the centreline gives EP (arc-length
progress of the box centre) and LK (distance of the centre); objects give NC and TTC (only an object's speed
magnitude is read, for NAVSIM's "stopped track" test, so a velocity not along the heading is given as a 2-D vector
and reduced to its magnitude); the past states give HC (none: HC = 1); the previous plan's states give EC.

Every result carries ``metric_version``; its HC and EC results carry their evidence (the six filtered comfort
signals; EC's four RMS values with their limits) in ``SceneScore.metrics[...].evidence``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.scene import (
    AGENT_NUM_SAMPLES,
    AGENT_T0_INDEX,
    PACIFICA,
    AgentTracks,
    EgoFootprint,
    EgoLog,
    Lane,
    MapPolygon,
    Scene,
    SceneIdentity,
    SceneMap,
    SceneRole,
    TrafficLight,
)
from evalkit.core.tracker import initial_ego_state, simulate_plan
from evalkit.core.traffic import TrafficFrames, TrafficInput, simulate_traffic
from evalkit.core.types import (
    STATE_SIZE,
    AgentType,
    DrivingCommand,
    TrafficPolicy,
    Trajectory,
    TrajectoryError,
    agent_type,
)
from evalkit.core.validation import check_scene
from evalkit.metrics.comfort import extended_comfort, history_series
from evalkit.metrics.context import map_layers, observation_from_traffic
from evalkit.metrics.definition import EPDMS, MetricDefinition, definition
from evalkit.metrics.epdms import ProposalScore, SceneScore, assemble, assemble_pdms, score_proposals
from evalkit.metrics.pdm_closed import pdm_closed
from evalkit.metrics.progress import normalised_progress
from evalkit.metrics.settings import NOMINAL, MetricSettings

REAL_ROLES = (SceneRole.SINGLE, SceneRole.ORIGINAL, SceneRole.PREVIOUS)
FROM_SCENE = "from-scene"
"""``history`` default of :func:`score_rollout`: NAVSIM's 14 past states built from the scene's 1.5 s ego log."""


@dataclass(frozen=True)
class ScoringOptions:
    traffic: TrafficPolicy = TrafficPolicy.REACTIVE
    """"reactive" (IDM vehicles react to the simulated ego; navhard's policy) or "log" (replay); a string is taken."""
    human_filter: bool | None = None
    """NAVSIM's false-positive filter; None applies it to real (logged) scenes only, as NAVSIM does."""
    reference: bool = True
    """Score PDM-Closed for EP's normaliser; without it EP is normalised by the agent alone."""
    metric: str = "epdms"
    """"epdms" (NAVSIM v2) or "pdms" (NAVSIM v1.1: no human filter, no history, no EC)."""
    settings: MetricSettings = NOMINAL
    """The sub-metrics' knobs (TTC horizon, LK deviation, EP's 5 m rule): NAVSIM's unless a sensitivity study turns
    them (EPDMS; the reference planner keeps NAVSIM's)."""

    def __post_init__(self):
        object.__setattr__(self, "traffic", TrafficPolicy.parse(self.traffic, "traffic"))
        if self.human_filter not in (None, True, False) or not isinstance(self.human_filter, (bool, type(None))):
            raise ValueError(f"human_filter: expected None (auto), True or False, got {self.human_filter!r}")
        if self.definition is not EPDMS and self.human_filter:
            raise ValueError(f"human_filter: {self.metric} has no human filter (NAVSIM v1.1); expected None or False")

    @property
    def definition(self) -> MetricDefinition:
        return definition(self.metric)


def scene_initial_state(scene: Scene) -> np.ndarray:
    ego = scene.ego
    return initial_ego_state(ego.current_pose, ego.history_velocity[-1], ego.history_acceleration[-1])


def _check_states(states: np.ndarray, what: str) -> np.ndarray:
    states = np.asarray(states, dtype=np.float64)
    if states.shape != (C.NUM_SIM_STATES, STATE_SIZE):
        raise TrajectoryError(
            f"{what}: expected shape ({C.NUM_SIM_STATES}, {STATE_SIZE}) simulated states, got {states.shape}"
        )
    if not np.all(np.isfinite(states)):
        raise TrajectoryError(f"{what}: non-finite values")
    return states


def _check_frames(frames: TrafficFrames, what: str) -> TrafficFrames:
    if frames.x.shape[1] != C.NUM_SIM_STATES:
        raise ValueError(f"{what}: expected {C.NUM_SIM_STATES} steps of object boxes, got {frames.x.shape[1]}")
    return frames


def human_simulation(scene: Scene, policy: str) -> tuple[np.ndarray, TrafficFrames]:
    """The logged expert's 8 poses simulated like any plan (41, 11), and the traffic reacting to them (``policy``)."""
    if scene.ego.future_poses is None:
        raise ValueError(f"{scene.token}: the scene has no expert future; give the human's states to score_rollout")
    states = simulate_plan(scene_initial_state(scene), Trajectory(scene.ego.future_poses))
    return states, simulate_traffic(TrafficInput.from_scene(scene), states, policy)


def human_rollout(scene: Scene, policy: str):
    """The logged expert's simulated states and the observation of the traffic reacting to them."""
    states, frames = human_simulation(scene, policy)
    return states, observation_from_traffic(frames, scene.traffic_lights, scene.map)


def human_metrics(human: ProposalScore, settings: MetricSettings = NOMINAL) -> dict:
    """The human is scored alone, without history: its EP is normalised by itself (so 1) and its HC is 1."""
    return dict(
        human.metrics,
        ep=normalised_progress(
            human.progress_m, [(human.progress_m, human.multiplier_product)], settings.ep_min_progress_m
        ),
    )


def _history(scene: Scene, history) -> np.ndarray | None:
    if isinstance(history, str) and history == FROM_SCENE:
        ego = scene.ego
        return history_series(ego.history_pose, ego.history_velocity, ego.history_acceleration)
    if history is None:
        return None
    past = np.asarray(history, dtype=np.float64)
    if past.ndim != 2 or past.shape[1] != STATE_SIZE or len(past) < 1 or not np.all(np.isfinite(past)):
        raise TrajectoryError(
            f"history: expected finite past states (H >= 1, {STATE_SIZE}) at 0.1 s before t = 0, got shape {past.shape}"
        )
    return past


def _use_filter(scene: Scene, options: ScoringOptions, human_states) -> bool:
    if not options.definition.filtered:
        return False
    if options.human_filter is not None:
        return options.human_filter
    return scene.identity.role in REAL_ROLES and (human_states is not None or scene.ego.future_poses is not None)


def score_rollout(
    scene: Scene,
    ego_states: np.ndarray,
    frames: TrafficFrames,
    options: ScoringOptions = ScoringOptions(),
    previous_states: np.ndarray | None = None,
    previous_offset_s: float | None = None,
    *,
    reference_states: np.ndarray | None = None,
    human_states: np.ndarray | None = None,
    human_frames: TrafficFrames | None = None,
    history=FROM_SCENE,
    centerline: np.ndarray | None = None,
) -> SceneScore:
    """Score simulated ego states (41, 11) among background objects ``frames`` (41 steps) on ``scene``.

    - ``previous_states`` (41, 11): the simulated states of the plan made ``previous_offset_s`` (about 0.5 s,
      0 < offset < 0.55) earlier, for EC; without them EC is invalid (NaN) and drops out of the score's weights.
    - ``reference_states`` (41, 11): the reference planner's simulated states (NAVSIM's PDM-Closed slot), scored
      in ``frames`` as NAVSIM does; EP is normalised by the larger of its and the agent's progress x multiplier
      product. Without them evalkit plans PDM-Closed itself (``options.reference``).
    - ``human_states`` (41, 11): the human's simulated states for the false-positive filter, and ``human_frames``
      the objects around the human (its own traffic rollout); without ``human_frames`` evalkit simulates the traffic
      reacting to ``human_states`` (``options.traffic``). Without ``human_states`` evalkit simulates the scene's
      expert future. The human is scored with no past (HC 1) and its EP normalised by itself, as in NAVSIM.
    - ``options.metric``: "pdms" scores NAVSIM v1.1's PDMS instead (no human filter, no history, no EC: the
      ``human_*``, ``history`` and ``previous_*`` inputs are not read).
    - ``history``: the past states HC prepends, (H, 11) at 0.1 s steps ending 0.1 s before t = 0 (NAVSIM uses 14,
      -1.5 ... -0.2 s, and treats them as evenly spaced); ``None`` for no past (HC = 1, NAVSIM's rule without a past
      trajectory); by default built from the scene's 16-sample ego log (no past if the scene has only t = 0).
    - ``centerline`` (P, 2) world [m]: PDM-Closed's centreline for EP and LK, instead of the one evalkit builds from
      the starting lane along its route successors.
    """
    ego_states = _check_states(ego_states, "ego_states")
    frames = _check_frames(frames, "frames")
    footprint = scene.ego.footprint
    layers = map_layers(scene.map, scene.ego.current_pose, centerline, footprint)
    obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
    pdms = options.definition is not EPDMS
    rows, observations, histories = [ego_states], [obs], [None if pdms else _history(scene, history)]
    if reference_states is not None:
        rows.append(_check_states(reference_states, "reference_states"))
    elif options.reference:  # PDM-Closed plans in the traffic that reacted to the agent (a NAVSIM quirk)
        rows.append(pdm_closed(scene_initial_state(scene), layers, obs).states)
    has_reference = len(rows) == 2
    if has_reference:
        observations.append(obs)
        histories.append(None)  # only its multipliers and progress matter
    use_filter = _use_filter(scene, options, human_states)
    if use_filter:
        if human_states is None:
            states, human_obs = human_rollout(scene, options.traffic)
        else:
            states = _check_states(human_states, "human_states")
            if human_frames is None:
                human_frames = simulate_traffic(TrafficInput.from_scene(scene), states, options.traffic)
            human_obs = observation_from_traffic(
                _check_frames(human_frames, "human_frames"), scene.traffic_lights, scene.map
            )
        rows.append(states)
        observations.append(human_obs)
        histories.append(None)
    scored = score_proposals(
        np.stack(rows), layers, observations, histories, options.definition, options.settings, footprint
    )
    reference = scored[1] if has_reference else None
    if pdms:
        return assemble_pdms(scene.token, scored[0], reference)
    human = human_metrics(scored[-1], options.settings) if use_filter else None
    ec = extended_comfort(ego_states, previous_states, previous_offset_s)
    return assemble(scene.token, scored[0], reference, ec, human, options.settings)


def score_plan(
    scene: Scene,
    plan: Trajectory | np.ndarray,
    options: ScoringOptions = ScoringOptions(),
    previous_states: np.ndarray | None = None,
    previous_offset_s: float | None = None,
    **rollout_inputs,
) -> tuple[SceneScore, np.ndarray]:
    """Simulate and score 8 planned rear-axle poses (ego frame, 0.5 s apart). Returns the score and the simulated
    ego states (41, 11), which the caller keeps for the next frame's EC. ``rollout_inputs`` are passed on to
    :func:`score_rollout` (``reference_states``, ``human_states``, ``human_frames``, ``history``, ``centerline``)."""
    trajectory = plan if isinstance(plan, Trajectory) else Trajectory(plan)
    states = simulate_plan(scene_initial_state(scene), trajectory)
    frames = simulate_traffic(TrafficInput.from_scene(scene), states, options.traffic)
    return score_rollout(scene, states, frames, options, previous_states, previous_offset_s, **rollout_inputs), states


# --- scenes and objects from plain arrays -----------------------------------------------------------------------
def _object_speed(speed, velocity_xy, shape: tuple[int, int]) -> np.ndarray:
    if (speed is None) == (velocity_xy is None):
        raise ValueError("objects: give exactly one of speed (N, T) [m/s] and velocity_xy (N, T, 2) [m/s, world]")
    if velocity_xy is not None:
        v = np.asarray(velocity_xy, dtype=np.float64)
        if v.shape != shape + (2,):
            raise ValueError(f"velocity_xy: expected shape {shape + (2,)} [m/s, world], got {v.shape}")
        return np.hypot(v[..., 0], v[..., 1])  # NAVSIM reads |v| (the stopped-track test); direction is not used
    s = np.asarray(speed, dtype=np.float64)
    if s.shape != shape:
        raise ValueError(f"speed: expected shape {shape} [m/s], got {s.shape}")
    return s


def _object_arrays(ids, types, length_m, width_m, x, y, heading, speed, velocity_xy, valid):
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != len(ids):
        raise ValueError(f"x: expected shape (N={len(ids)}, T) box centres [m, world], got {x.shape}")
    shape = x.shape
    arrays = {"y": np.asarray(y, dtype=np.float64), "heading": np.asarray(heading, dtype=np.float64)}
    for name, arr in arrays.items():
        if arr.shape != shape:
            raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
    valid = np.ones(shape, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if valid.shape != shape:
        raise ValueError(f"valid: expected shape {shape}, got {valid.shape}")
    types = tuple(agent_type(t) for t in types)
    length = np.asarray(length_m, dtype=np.float64).reshape(len(ids))
    width = np.asarray(width_m, dtype=np.float64).reshape(len(ids))
    speed = _object_speed(speed, velocity_xy, shape)
    # what an unobserved sample holds is no value (a log's NaN there is fine); an observed NaN is refused later
    unobserved = lambda a: np.where(valid, a, 0.0)
    return (
        tuple(ids),
        types,
        length,
        width,
        unobserved(x),
        unobserved(arrays["y"]),
        unobserved(arrays["heading"]),
        unobserved(speed),
        valid,
    )


def object_frames(
    ids: Sequence[str],
    types: Sequence[AgentType | str],
    length_m,
    width_m,
    x,
    y,
    heading,
    *,
    speed=None,
    velocity_xy=None,
    valid=None,
) -> TrafficFrames:
    """Object boxes over the 41 scored steps (t = 0 ... 4.0 s), for :func:`score_rollout`'s ``frames``.

    ``x``, ``y`` (N, 41) box centres [m, world], ``heading`` (N, 41) [rad, world], sizes (N,) [m]; ``speed`` (N, 41)
    [m/s] or ``velocity_xy`` (N, 41, 2) [m/s, world]; ``valid`` (N, 41) where the object exists (default all).
    """
    arrays = _object_arrays(ids, types, length_m, width_m, x, y, heading, speed, velocity_xy, valid)
    if arrays[4].shape[1] != C.NUM_SIM_STATES:
        raise ValueError(f"x: expected {C.NUM_SIM_STATES} steps (t = 0 ... 4.0 s at 0.1 s), got {arrays[4].shape[1]}")
    return TrafficFrames(*arrays, reactive=np.zeros(len(ids), dtype=bool))


def object_tracks(
    ids: Sequence[str],
    types: Sequence[AgentType | str],
    length_m,
    width_m,
    x,
    y,
    heading,
    *,
    speed=None,
    velocity_xy=None,
    valid=None,
) -> AgentTracks:
    """A scene's background objects from arrays over t = 0 ... 4.0 s (N, 41), or -1.5 ... 4.0 s (N, 56) at 10 Hz
    (the layout of :class:`~evalkit.core.scene.AgentTracks`); units and frames as :func:`object_frames`. 41-sample
    tracks get an unobserved past. The future is what log replay shows and the path reactive IDM vehicles follow."""
    ids_, types_, length, width, x, y, heading, speed, valid = _object_arrays(
        ids, types, length_m, width_m, x, y, heading, speed, velocity_xy, valid
    )
    steps = x.shape[1]
    if steps == C.NUM_SIM_STATES:
        pad = lambda a, fill: np.concatenate([np.full((len(ids_), AGENT_T0_INDEX), fill, dtype=a.dtype), a], axis=1)
        x, y, heading, speed, valid = pad(x, 0.0), pad(y, 0.0), pad(heading, 0.0), pad(speed, 0.0), pad(valid, False)
    elif steps != AGENT_NUM_SAMPLES:
        raise ValueError(
            f"x: expected {C.NUM_SIM_STATES} (t = 0 ... 4 s) or {AGENT_NUM_SAMPLES} (-1.5 ... 4 s) samples "
            f"at 0.1 s, got {steps}"
        )
    return AgentTracks(ids_, types_, length, width, x, y, heading, speed, valid)


def build_scene(
    *,
    lanes: Sequence[Lane],
    polygons: Sequence[MapPolygon],
    route_lane_ids: Sequence[str],
    ego_pose,
    ego_velocity=(0.0, 0.0),
    ego_acceleration=(0.0, 0.0),
    objects: AgentTracks | None = None,
    traffic_lights: Sequence[TrafficLight] = (),
    human_poses=None,
    history: dict | None = None,
    driving_command: DrivingCommand = DrivingCommand.UNKNOWN,
    token: str = "scene",
    role: SceneRole = SceneRole.SINGLE,
    recorded: bool = False,
    ego_footprint: EgoFootprint = PACIFICA,
) -> Scene:
    """A scene from plain values, for :func:`score_plan` and :func:`score_rollout`.

    - ``ego_pose`` (3,): the current rear-axle pose (x [m], y [m], heading [rad]; world); ``ego_velocity`` and
      ``ego_acceleration`` (2,): rear-axle velocity [m/s] and acceleration [m/s^2] in the ego body frame (NAVSIM's
      initial state; its steering angle, steering rate, yaw rate and yaw acceleration are 0).
    - ``human_poses`` (8, 3): the logged expert's poses at 0.5 ... 4.0 s in the ego frame (for the human filter and
      the ``human`` agent); None if the log has none.
    - ``history``: ``{"pose": (16, 3), "velocity": (16, 2), "acceleration": (16, 2)}`` at -1.5 ... 0 s (10 Hz,
      world poses, body-frame velocity and acceleration, the last row equal to the current state) for HC, or P < 16
      rows of a shorter past ending at 0 s (HC over the 2 Hz samples it holds; under 0.5 s none); None for a scene
      with no past (HC = 1).
    - ``role``: :class:`~evalkit.core.scene.SceneRole`; real frames (single, original) get the human filter.
    - ``recorded``: the objects are a measured log (reactive traffic then uses the recorded-log rules,
      :attr:`~evalkit.core.scene.SceneIdentity.recorded`).
    - ``ego_footprint``: the scored ego box (:class:`~evalkit.core.scene.EgoFootprint`, the logged vehicle's);
      NAVSIM's Pacifica by default.

    The scene is checked by :func:`evalkit.core.validation.check_scene`, the rules a scene file is held to as well:
    a :class:`~evalkit.core.validation.SceneError` names the field that breaks one.
    """
    pose = np.asarray(ego_pose, dtype=np.float64).reshape(3)
    if history is None:
        hist_pose, hist_vel, hist_acc = (
            pose[None],
            np.asarray(ego_velocity, float).reshape(1, 2),
            np.asarray(ego_acceleration, float).reshape(1, 2),
        )
    else:
        hist_pose, hist_vel, hist_acc = (
            np.asarray(history[k], dtype=np.float64) for k in ("pose", "velocity", "acceleration")
        )
        samples = len(hist_pose) if hist_pose.ndim == 2 else 0
        for key, arr, cols in zip(("pose", "velocity", "acceleration"), (hist_pose, hist_vel, hist_acc), (3, 2, 2)):
            if arr.ndim != 2 or arr.shape != (samples, cols) or not 1 <= samples <= 16:
                raise ValueError(
                    f"history[{key!r}]: expected shape (P, {cols}) at 10 Hz ending at t = 0 (P = 16 for -1.5 ... 0 s, "
                    f"fewer for a shorter past; P the same for pose, velocity and acceleration), got {arr.shape}"
                )
    future = (
        None if human_poses is None else np.asarray(human_poses, dtype=np.float64).reshape(C.TRAJECTORY_NUM_POSES, 3)
    )
    try:
        command = DrivingCommand(driving_command)
    except ValueError:
        allowed = ", ".join(repr(c.value) for c in DrivingCommand)
        raise ValueError(f"driving_command: expected one of {allowed}, got {driving_command!r}") from None
    identity = SceneIdentity(
        token,
        log_id=token,
        timestamp_us=0,
        family="user",
        difficulty="unknown",
        split="user",
        role=role,
        recorded=bool(recorded),
    )
    scene = Scene(
        identity,
        SceneMap(tuple(lanes), tuple(polygons), tuple(route_lane_ids)),
        tuple(traffic_lights),
        objects if objects is not None else AgentTracks.empty(),
        EgoLog(hist_pose, hist_vel, hist_acc, future, command, ego_footprint),
    )
    return check_scene(scene)
