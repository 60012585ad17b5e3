"""One closed-loop drive: the agent re-plans every ``1 / replan_hz`` seconds from what it would see then, NAVSIM's
tracker executes each plan until the next one, and the traffic reacts, for the whole horizon.

The drive starts at a scene (a two-stage split's stage-1 original, or a one-stage frame) in that scene's world
(:mod:`evalkit.scenarios.worlds`: its generator's world simulated again, or one extrapolated from the scene alone). The first
plan is made on the scene itself, so a drive whose replan interval is 4 s executes exactly the one-stage rollout of
that plan for its first 4 s. Every later plan is made on a scene cut from the drive: the ego's simulated past as its
history, the objects the ego has met within 100 m with their simulated past and a constant-velocity future (the
drive's future is not known), the lights as the world's programme has them, the map around the ego, the
driving command of the route there, and the logged expert's poses 0.5 ... 4 s ahead in the current ego frame as
the "human" future (so the ``human`` agent drives the logged path, correcting its drift).

Frames and units: world frame [m, rad], 10 Hz steps from the drive's t = 0; states are the tracker's (T, 11).
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from evalkit.config import DriveSettings
from evalkit.core import constants as C
from evalkit.core.files import atomic_write
from evalkit.core.frames import absolute_to_relative_poses
from evalkit.core.geometry import point_polyline_distance
from evalkit.core.paths import cache_root
from evalkit.core.scene import (
    AGENT_NUM_SAMPLES,
    AGENT_T0_INDEX,
    PACIFICA,
    AgentTracks,
    EgoFootprint,
    EgoLog,
    Scene,
    SceneIdentity,
    SceneMap,
    SceneRole,
)
from evalkit.core.tracker import simulate_plan
from evalkit.core.traffic import RECORDED_RULES_VERSION, ReactiveTraffic, TrafficFrames, TrafficInput, log_replay
from evalkit.core.types import StateIndex as S
from evalkit.core.types import TrafficPolicy, Trajectory
from evalkit.metrics.api import ScoringOptions, scene_initial_state, score_rollout
from evalkit.metrics.closed_loop import WINDOW_STEPS, drive_progress_m, window_starts
from evalkit.metrics.comfort import extended_comfort
from evalkit.metrics.context import route_centerline, starting_lane
from evalkit.metrics.definition import CLS
from evalkit.metrics.epdms import SceneScore
from evalkit.scenarios.cutting import crop_map, cut_lights
from evalkit.scenarios.followups import light_programme
from evalkit.scenarios.worlds import EXTRAPOLATED, DriveWorld

EC_OFFSET_S = 0.5


@dataclass(frozen=True)
class PlanCall:
    """One re-planning of the drive: its step, the 8 ego-frame poses the agent returned and their 4 s rollout."""

    step: int
    poses: np.ndarray
    rollout: np.ndarray
    """(41, 11) the plan simulated from the state at ``step`` (executed until the next call)."""


def drive_traffic_input(world: DriveWorld, num_states: int, footprint: EgoFootprint = PACIFICA) -> TrafficInput:
    """Every object of the world, its log from the scene's -1.5 s on (where the scene's own tracks begin, so a
    vehicle's path is sampled from the same first point as the scene's traffic samples it), with the lights'
    programme at each drive step. In a world with a log (regenerated or recorded), vehicles drive as logged until the
    ego (of ``footprint``) presses them harder than the logged driver did (:attr:`TrafficInput.follow_log`,
    :attr:`TrafficInput.logged_ego`); an extrapolated world's objects have no log past the scene's 4 s, only a
    constant-velocity forecast, so its vehicles are the pseudo-simulation's pure IDM."""
    k0 = world.k0
    tracks = world.tracks.subset(None, slice(k0 - AGENT_T0_INDEX, None))
    polygons, states = light_programme(world.tracks, world.full_map, k0, num_states)
    path_samples = None if world.logged_until is None else world.logged_until - (k0 - AGENT_T0_INDEX)
    logged = world.source != EXTRAPOLATED
    pose = world.tracks.ego_pose[k0 - AGENT_T0_INDEX :]
    centre = pose[:, :2] + footprint.rear_axle_to_center_m * np.column_stack([np.cos(pose[:, 2]), np.sin(pose[:, 2])])
    speed = np.hypot(*world.tracks.ego_velocity[k0 - AGENT_T0_INDEX :].T)
    return TrafficInput(
        **tracks.track_fields(),
        t0_index=AGENT_T0_INDEX,
        scene_map=world.full_map,
        light_polygons=polygons,
        light_states=states,
        path_samples=path_samples,
        recorded=world.recorded,
        ego_footprint=footprint,
        follow_log=logged,
        logged_ego=np.column_stack([centre, pose[:, 2], speed]) if logged else None,
    )


class _Replay:
    """Log-replay traffic with :class:`ReactiveTraffic`'s stepping interface."""

    def __init__(self, inp: TrafficInput, ego_state0: np.ndarray, num_states: int):
        self._frames = log_replay(inp, np.repeat(ego_state0[None], num_states, axis=0))
        self.inp = inp.subset(np.isin(np.array(inp.ids, dtype=object), np.array(self._frames.ids, dtype=object)))
        self.step = 0

    def advance(self, ego: np.ndarray) -> None:
        self.step += 1

    def frames(self, stop: int | None = None) -> TrafficFrames:
        stop = self.step + 1 if stop is None else stop
        return self._frames.subset(None, slice(0, stop))


def _window_map(full_map: SceneMap, xy: np.ndarray) -> SceneMap:
    """The map of a scene at world position ``xy`` [m]: ``crop_map``'s 100 m, widened to the nearest lane when the
    ego has driven farther than that from every road (off the road long before: the window is still scored, DAC 0,
    instead of having no lane to start the scorer's centreline from)."""
    scene_map = crop_map(full_map, xy)
    if scene_map.lanes or not full_map.lanes:
        return scene_map
    nearest_m = min(point_polyline_distance(xy[None], lane.centerline)[0] for lane in full_map.lanes)
    return crop_map(full_map, xy, nearest_m + C.SCENE_RADIUS_M)


class Drive:
    """The state of one closed-loop drive from ``scene`` in ``world``: :meth:`scene_now` is what the agent plans
    on, :meth:`execute` runs its plan until the next re-planning, :attr:`done` says when the horizon is reached."""

    def __init__(self, scene: Scene, world: DriveWorld, settings: DriveSettings = DriveSettings()):
        cap = world.max_horizon_s
        self.capped_by_log = cap is not None and settings.horizon_s > cap
        if self.capped_by_log:  # a recorded log ends: the drive does too (DriveSettings refuses a cap under 4 s)
            settings = replace(settings, horizon_s=cap)
        if world.num_steps_after_t0 < settings.num_steps + C.NUM_SIM_STEPS:
            raise ValueError(
                f"scene {scene.token}: its world holds {world.num_steps_after_t0} steps after t = 0, a drive "
                f"of {settings.horizon_s} s needs {settings.num_steps + C.NUM_SIM_STEPS}"
            )
        self.scene, self.world, self.settings = scene, world, settings
        n = settings.num_steps
        state0 = scene_initial_state(scene)
        self.states = np.zeros((n + 1, len(state0)))
        self.states[0] = state0
        self.step = 0
        inp = drive_traffic_input(world, n + 1, scene.ego.footprint)
        cls = ReactiveTraffic if settings.traffic is TrafficPolicy.REACTIVE else _Replay
        self.traffic = cls(inp, self.states[0], n + 1)
        self.calls: list[PlanCall] = []
        self.failure: str | None = None

    @property
    def done(self) -> bool:
        return self.failure is not None or self.step >= self.settings.num_steps

    @property
    def time_s(self) -> float:
        return self.step * C.SIM_DT_S

    def scene_now(self) -> Scene:
        """The scene the agent plans on now (the drive's start scene at t = 0)."""
        return self.scene if self.step == 0 else self.scene_at(self.step)

    def fail(self, reason: str) -> None:
        """The agent could not plan: the drive ends here, invalid, with ``reason``."""
        self.failure = f"at {self.time_s:.1f} s of the drive: {reason}"

    def execute(self, poses: np.ndarray) -> int:
        """Track the 8 ego-frame poses from the current state until the next re-planning (or the horizon); returns
        the number of steps driven."""
        if self.done:
            raise RuntimeError("the drive is over")
        j = self.step
        rollout = simulate_plan(self.states[j], Trajectory(poses))
        self.calls.append(PlanCall(j, np.asarray(poses, dtype=np.float64), rollout))
        n = min(self.settings.replan_steps, self.settings.num_steps - j)
        for m in range(1, n + 1):
            self.traffic.advance(self.states[j + m - 1])
            self.states[j + m] = rollout[m]
        self.step = j + n
        return n

    def follow_log(self) -> None:
        """Drive the world's logged expert states themselves for the whole horizon, without a planner or the
        tracker (the traffic reacting to them as to any drive): the known answer a ``human`` drive is checked
        against. Steering and yaw-rate columns stay 0 (the log has none; no metric reads them)."""
        if self.step:
            raise RuntimeError("follow_log starts a drive: this one has driven already")
        tracks, k0, n = self.world.tracks, self.world.k0, self.settings.num_steps
        for m in range(1, n + 1):
            self.traffic.advance(self.states[m - 1])
            self.states[m, [S.X, S.Y, S.HEADING]] = tracks.ego_pose[k0 + m]
            self.states[m, [S.VELOCITY_X, S.VELOCITY_Y]] = tracks.ego_velocity[k0 + m]
            self.states[m, [S.ACCELERATION_X, S.ACCELERATION_Y]] = tracks.ego_acceleration[k0 + m]
        self.step = n

    # --- scenes cut from the drive ---------------------------------------------------------------------------------
    def frames(self) -> TrafficFrames:
        """The objects at every step driven so far (t = 0 ... now)."""
        return self.traffic.frames()

    def scene_at(self, j: int) -> Scene:
        """The scene at drive step ``j`` <= now (see the module); its agents' future is a constant-velocity forecast."""
        if j > self.step:
            raise ValueError(f"step {j} is not driven yet (now {self.step})")
        world, scene, k0 = self.world, self.scene, self.world.k0
        ego = self._ego_log(j)
        xy = ego.current_pose[:2]
        scene_map = _window_map(world.full_map, xy)
        ident = scene.identity
        identity = SceneIdentity(
            f"{ident.token}-cl{j:03d}",
            ident.log_id,
            ident.timestamp_us + j * 100_000,
            ident.family,
            ident.difficulty,
            ident.split,
            SceneRole.SYNTHETIC_NOW,
            original_token=ident.token,
            tags=ident.tags + ("closed_loop",),
            recorded=ident.recorded,
        )
        return Scene(
            identity,
            scene_map,
            cut_lights(world.tracks, k0 + j, scene_map),
            self._agents_at(j, xy),
            ego,
            {"closed_loop_from": ident.token, "drive_step": j},
        )

    def _ego_log(self, j: int) -> EgoLog:
        past = self.scene.ego
        driven = self.states[: j + 1]
        # the logged past before the drive's t = 0, then the drive's own states; the last 1.5 s of that
        history = lambda logged, cols: np.vstack([logged[:-1], driven[:, cols]])[-AGENT_T0_INDEX - 1 :]
        pose = history(past.history_pose, [S.X, S.Y, S.HEADING])
        vel = history(past.history_velocity, [S.VELOCITY_X, S.VELOCITY_Y])
        acc = history(past.history_acceleration, [S.ACCELERATION_X, S.ACCELERATION_Y])
        tracks, k = self.world.tracks, self.world.k0 + j
        future_idx = np.minimum(k + 5 * (np.arange(C.TRAJECTORY_NUM_POSES) + 1), len(tracks.times_s) - 1)
        future = absolute_to_relative_poses(pose[-1], tracks.ego_pose[future_idx])
        return EgoLog(
            np.ascontiguousarray(pose),
            np.ascontiguousarray(vel),
            np.ascontiguousarray(acc),
            np.ascontiguousarray(future),
            self.world.driving_command(pose[-1, :2]),
            past.footprint,
        )

    def _agents_at(self, j: int, ego_xy: np.ndarray) -> AgentTracks:
        frames, inp = self.frames(), self.traffic.inp
        t0 = inp.t0_index
        past = lambda log, sim: np.concatenate([log[:, t0 - AGENT_T0_INDEX : t0], sim[:, : j + 1]], axis=1)[
            :, -AGENT_T0_INDEX - 1 :
        ]
        x, y = past(inp.x, frames.x), past(inp.y, frames.y)
        heading, speed, valid = (
            past(inp.heading, frames.heading),
            past(inp.speed, frames.speed),
            past(inp.valid, frames.valid),
        )
        near = np.any(valid & (np.hypot(x - ego_xy[0], y - ego_xy[1]) <= C.SCENE_RADIUS_M), axis=1) & valid[:, -1]
        dt = np.arange(1, AGENT_NUM_SAMPLES - AGENT_T0_INDEX) * C.SIM_DT_S
        fut = lambda a: np.repeat(a[:, -1:], len(dt), axis=1)
        fx = x[:, -1:] + np.cos(heading[:, -1:]) * speed[:, -1:] * dt
        fy = y[:, -1:] + np.sin(heading[:, -1:]) * speed[:, -1:] * dt
        full = dict(
            x=np.hstack([x, fx]),
            y=np.hstack([y, fy]),
            heading=np.hstack([heading, fut(heading)]),
            speed=np.hstack([speed, fut(speed)]),
            valid=np.hstack([valid, fut(valid)]),
        )
        keep = np.flatnonzero(near)
        return AgentTracks(
            tuple(inp.ids[i] for i in keep),
            tuple(inp.types[i] for i in keep),
            inp.length_m[keep].copy(),
            inp.width_m[keep].copy(),
            **{k: np.where(full["valid"], v, 0.0)[keep] if k != "valid" else v[keep] for k, v in full.items()},
        )

    # --- scoring ---------------------------------------------------------------------------------------------------
    def window_scene(self, w: int) -> Scene:
        return self.scene if w == 0 else self.scene_at(w)

    def score_window(
        self, w: int, options: ScoringOptions, logged: Mapping[str, float] | None = None
    ) -> tuple[Scene, SceneScore, float]:
        """The EPDMS of the 4 s window from step ``w`` (driven already) and that window's EC (NaN where the drive did
        not re-plan both at ``w`` and 0.5 s before). ``logged``: the logged expert's own values in this window
        (:func:`logged_window_values`), whose zeros filter the window as the human's do (:func:`log_filter`)."""
        if w + WINDOW_STEPS > self.step:
            raise ValueError(f"window {w} ... {w + WINDOW_STEPS} is not driven yet (now {self.step})")
        scene = self.window_scene(w)
        frames = self.traffic.frames(w + WINDOW_STEPS + 1)
        frames = frames.subset(None, slice(w, w + WINDOW_STEPS + 1))
        score = score_rollout(scene, self.states[w : w + WINDOW_STEPS + 1], frames, options)
        if logged is not None:
            score = log_filter(score, logged)
        by_step = {c.step: c for c in self.calls}
        now, before = by_step.get(w), by_step.get(w - int(round(EC_OFFSET_S / C.SIM_DT_S)))
        ec = (
            extended_comfort(now.rollout, before.rollout, EC_OFFSET_S).value
            if now is not None and before is not None
            else math.nan
        )
        return scene, score, float(ec)

    def windows(self) -> tuple[int, ...]:
        return window_starts(self.settings.num_steps)

    def progress_m(self) -> float:
        """Metres the drive gained along the route centreline from its start lane (on the world's whole map)."""
        return drive_progress_m(self.states[: self.step + 1], drive_centerline(self.scene, self.world))


def drive_centerline(scene: Scene, world: DriveWorld) -> np.ndarray:
    pose = scene.ego.current_pose
    return route_centerline(world.full_map, starting_lane(world.full_map, pose))


# --- the reference drive (EP's normaliser) -------------------------------------------------------------------------
def _reference_key(scene: Scene, world: DriveWorld, settings: DriveSettings) -> str:
    digest = hashlib.sha256()
    for part in (
        CLS.version,
        world.source,
        scene.token,
        settings.horizon_s,
        settings.replan_hz,
        settings.traffic.value,
        json.dumps(scene.extras.get("generator")),
        json.dumps(scene.extras.get("seed")),
    ):
        digest.update(str(part).encode() + b"|")
    digest.update(np.ascontiguousarray(scene.ego.history_pose).tobytes())
    digest.update(np.ascontiguousarray(scene.agents.x).tobytes())
    if world.recorded:  # a re-import with another converter may keep the tokens: the log itself decides
        digest.update(RECORDED_RULES_VERSION.encode())
        for array in (world.tracks.x, world.tracks.y, world.tracks.ego_pose):
            digest.update(np.ascontiguousarray(array).tobytes())
        digest.update(str(len(world.full_map.lanes)).encode())
    return digest.hexdigest()[:24]


def log_filter(score: SceneScore, logged: Mapping[str, float]) -> SceneScore:
    """``score`` with every sub-metric its definition filters set to 1 where the logged expert scored exactly 0 in
    the same window (NAVSIM's false-positive filter, the log standing in for the human's rollout)."""
    definition = score.definition
    hit = tuple(m for m in definition.filtered if logged.get(m) == 0.0 and score.values[m] != 1.0)
    if not hit:
        return score
    values = dict(score.values, **dict.fromkeys(hit, 1.0))
    filtered = tuple(m for m in definition.names if m in score.filtered or m in hit)
    return replace(score, values=values, score=definition.score(values), filtered=filtered)


def logged_window_values(
    scene: Scene, world: DriveWorld, settings: DriveSettings, options: ScoringOptions, cache: bool = True
) -> tuple[dict[str, float], ...] | None:
    """Per 4 s window of the drive from ``scene``, the sub-metrics the world's logged expert scores when it drives
    the drive itself (:meth:`Drive.follow_log`: no planner, no tracker; EP by its own progress), before any filter.
    A drive's windows are filtered by them (:func:`log_filter`): where the log itself collides, leaves the road or
    runs a light, no planner is held to what its world's expert fails. NAVSIM's filter sees only a log's start (a
    drive's first window keeps it); the later windows start where the drive put the ego, so their filter is the
    log's own drive. None where there is no log (an extrapolated world), no filter (PDMS) or the filter is off.
    Cached beside the reference drive (it does not depend on the agent)."""
    if world.source == EXTRAPOLATED or not options.definition.filtered or options.human_filter is False:
        return None
    plain = replace(options, human_filter=False, reference=False)

    def drive_the_log() -> list[dict[str, float]]:
        drive = Drive(scene, world, settings)
        drive.follow_log()
        return [{m: float(v) for m, v in drive.score_window(w, plain)[1].values.items()} for w in drive.windows()]

    key = hashlib.sha256(repr(plain).encode()).hexdigest()[:8]
    name = f"{_reference_key(scene, world, settings)}-log-{key}"
    return tuple(_kept(name, "windows", scene.token, cache, drive_the_log))


def _kept(name: str, field: str, token: str, cache: bool, make):
    """``make()``, kept as ``field`` in ``$EVALKIT_CACHE/closed-loop-reference/NAME.json`` when ``cache``."""
    path = cache_root() / "closed-loop-reference" / f"{name}.json"
    if cache and path.is_file():
        try:
            return json.loads(path.read_text())[field]
        except (OSError, ValueError, KeyError):
            pass
    value = make()
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, json.dumps({field: value, "token": token, "metric_version": CLS.version}).encode())
    return value


def reference_progress_m(scene: Scene, world: DriveWorld, settings: DriveSettings, cache: bool = True) -> float:
    """How far PDM-Closed gets along the route when it drives the same start closed-loop (in its own reacting
    world); cached under ``$EVALKIT_CACHE/closed-loop-reference`` (it does not depend on the agent)."""

    def drive_pdm_closed() -> float:
        from evalkit.agents.base import agent_input_from_scene, call_agent
        from evalkit.agents.baselines import PDMClosedAgent

        agent, drive = PDMClosedAgent(), Drive(scene, world, settings)
        while not drive.done:
            now = drive.scene_now()
            drive.execute(call_agent(agent, agent_input_from_scene(now), now).poses)
        return drive.progress_m()

    return float(_kept(_reference_key(scene, world, settings), "progress_m", scene.token, cache, drive_pdm_closed))
