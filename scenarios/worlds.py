"""The world around a scene for longer than its 4 s: what a closed-loop drive (``evalkit run --mode closed-loop``)
needs beyond the scene file.

A built-in split's scene names the world it was cut from (its generator version, seed, family and difficulty), and
that world is simulated again, for as long as the drive needs: highway-env's run is deterministic in its seed and
its first steps do not depend on how long it runs, so the regenerated log holds the scene exactly (checked when it
is made: the scene's ego history and objects must come out of it bit for bit, or the world is refused). Every
object's logged path, the whole road network, the traffic lights' programme ("lights change as generated") and the
logged expert then exist for the whole drive.

Any other scene (a user's, or one from an older generator) gets an *extrapolated* world: its objects continue at
constant velocity after its 4 s, its lights hold their last state, its map is its own 100 m crop and its expert
continues at constant velocity after its 8 logged poses. The world's ``source`` says which one a drive had.

All positions are in the evalkit world frame [m, rad]; the log is at 10 Hz.
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass

import numpy as np

from evalkit.core import constants as C
from evalkit.core.files import atomic_write
from evalkit.core.frames import relative_to_absolute_poses
from evalkit.core.highway.export import WorldTracks
from evalkit.core.paths import cache_root
from evalkit.core.scene import AGENT_T0_INDEX, Scene, SceneMap
from evalkit.core.types import AgentType, DrivingCommand

GENERATOR = "generator"
EXTRAPOLATED = "extrapolated"
WORLD_MARGIN_S = C.NUM_SIM_STEPS * C.SIM_DT_S + 0.5
"""Log time a drive's world holds after its horizon [s]: the last frames' 4 s of object future and expert poses."""


class WorldError(ValueError):
    """A scene's world could not be made (the regenerated log does not hold the scene); names the scene."""


@dataclass(frozen=True)
class DriveWorld:
    """A log around one scene: ``tracks`` (objects, the expert ego, the lights; 10 Hz) with the scene's t = 0 at
    index ``k0``, the road network ``full_map``, and how to give the driving command anywhere."""

    source: str
    """:data:`GENERATOR` (the scene's own world simulated again) or :data:`EXTRAPOLATED` (from the scene alone)."""
    tracks: WorldTracks
    k0: int
    full_map: SceneMap
    spec: object | None = None
    """The generator's :class:`~evalkit.core.highway.spec.WorldSpec` (route and commands); None when extrapolated."""
    command: DrivingCommand = DrivingCommand.UNKNOWN
    """An extrapolated world's command (the scene's own), everywhere."""
    logged_until: int | None = None
    """Log index where an extrapolated world's logged samples end (the constant-velocity forecast begins); None: all
    logged."""

    @property
    def num_steps_after_t0(self) -> int:
        return len(self.tracks.times_s) - 1 - self.k0

    def driving_command(self, ego_xy: np.ndarray) -> DrivingCommand:
        if self.spec is None:
            return self.command
        from evalkit.scenarios.cutting import driving_command

        return driving_command(self.spec, self.full_map, np.asarray(ego_xy, dtype=np.float64))


def world_steps(horizon_s: float) -> int:
    """Log steps after t = 0 a drive of ``horizon_s`` needs."""
    return int(round((horizon_s + WORLD_MARGIN_S) / C.SIM_DT_S))


def scene_world(scene: Scene, horizon_s: float, cache: bool = True) -> DriveWorld:
    """The world of ``scene`` for a drive of ``horizon_s`` seconds: regenerated when the scene says from which world
    of the current generator it was cut, extrapolated otherwise (see the module)."""
    from evalkit.scenarios.splits import GENERATOR_VERSION

    extras = scene.extras or {}
    if extras.get("generator") == GENERATOR_VERSION and "seed" in extras:
        return _regenerated(scene, horizon_s, cache)
    return extrapolated_world(scene, horizon_s)


# --- the generator's world ----------------------------------------------------------------------------------------
def _regenerated(scene: Scene, horizon_s: float, cache: bool) -> DriveWorld:
    from evalkit.core.highway.export import export_map
    from evalkit.scenarios.generation import EVENT_T_S
    from evalkit.scenarios.generators.families import FAMILIES

    ident, seed = scene.identity, int(scene.extras["seed"])
    if ident.family not in FAMILIES:
        raise WorldError(f"scene {scene.token}: family {ident.family!r} is not a generator family")
    spec = FAMILIES[ident.family](np.random.default_rng(seed), ident.difficulty, EVENT_T_S)
    k0 = int(round(ident.timestamp_us / 1e5))
    duration_s = (k0 + world_steps(horizon_s)) * C.SIM_DT_S
    tracks = _cached_tracks(spec, seed, duration_s, ident, cache)
    world = DriveWorld(GENERATOR, tracks, k0, export_map(spec), spec)
    _check_holds(world, scene)
    return world


def _cache_key(ident, seed: int, duration_s: float) -> str:
    from evalkit.scenarios.splits import GENERATOR_VERSION

    text = f"{GENERATOR_VERSION}|{ident.family}|{ident.difficulty}|{seed}|{duration_s:.1f}"
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def _cached_tracks(spec, seed: int, duration_s: float, ident, cache: bool) -> WorldTracks:
    from evalkit.core.highway.export import export_tracks
    from evalkit.core.highway.world import run_world

    path = cache_root() / "worlds" / f"{_cache_key(ident, seed, duration_s)}.npz"
    if cache and path.is_file():
        try:
            return _read_tracks(path)
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is made again
    tracks = export_tracks(run_world(spec, duration_s + 0.05, seed))
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write(path, _tracks_bytes(tracks))
    return tracks


ARRAYS = (
    "times_s",
    "length_m",
    "width_m",
    "x",
    "y",
    "heading",
    "speed",
    "valid",
    "ego_pose",
    "ego_velocity",
    "ego_acceleration",
    "ego_crashed",
    "light_states",
)


def _tracks_bytes(tracks: WorldTracks) -> bytes:
    meta = {
        "ids": list(tracks.ids),
        "types": [t.value for t in tracks.types],
        "light_ids": list(tracks.light_ids),
        "light_lane_ids": [list(lanes) for lanes in tracks.light_lane_ids],
    }
    buf = io.BytesIO()
    np.savez(
        buf, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **{k: getattr(tracks, k) for k in ARRAYS}
    )
    return buf.getvalue()


def _read_tracks(path) -> WorldTracks:
    with np.load(path) as data:
        meta = json.loads(data["meta"].tobytes().decode())
        arrays = {k: data[k] for k in ARRAYS}
    return WorldTracks(
        ids=tuple(meta["ids"]),
        types=tuple(AgentType(t) for t in meta["types"]),
        light_ids=tuple(meta["light_ids"]),
        light_lane_ids=tuple(tuple(lanes) for lanes in meta["light_lane_ids"]),
        **arrays,
    )


def _check_holds(world: DriveWorld, scene: Scene) -> None:
    """The regenerated log must hold the scene bit for bit: its ego history and its objects' samples."""
    k0, tracks = world.k0, world.tracks
    hist = len(scene.ego.history_pose)
    if k0 - hist + 1 < 0 or world.num_steps_after_t0 < C.NUM_SIM_STEPS:
        raise WorldError(f"scene {scene.token}: its world's log does not reach around log index {k0}")
    if not np.array_equal(tracks.ego_pose[k0 - hist + 1 : k0 + 1], scene.ego.history_pose):
        raise WorldError(
            f"scene {scene.token}: the regenerated world's expert is not the scene's ego (another generator?)"
        )
    index = {oid: i for i, oid in enumerate(tracks.ids)}
    window = slice(k0 - AGENT_T0_INDEX, k0 - AGENT_T0_INDEX + scene.agents.x.shape[1])
    for j, oid in enumerate(scene.agents.ids):
        i = index.get(oid)
        if i is None or not np.array_equal(tracks.x[i, window], scene.agents.x[j]):
            raise WorldError(
                f"scene {scene.token}: object {oid!r} of the scene is not in its regenerated world as logged"
            )


# --- a world from the scene alone ---------------------------------------------------------------------------------
def _continue_tracks(x, y, heading, speed, valid, steps: int):
    """Every (N, T) array extended by ``steps`` samples: objects seen at the last sample go on at constant velocity
    along their heading; the others stay gone."""
    n, t_len = x.shape
    out = [np.zeros((n, t_len + steps)) for _ in range(4)] + [np.zeros((n, t_len + steps), bool)]
    for arr, src in zip(out, (x, y, heading, speed, valid)):
        arr[:, :t_len] = src
    dt = (np.arange(steps) + 1) * C.SIM_DT_S
    for i in np.flatnonzero(valid[:, -1]):
        out[0][i, t_len:] = x[i, -1] + np.cos(heading[i, -1]) * speed[i, -1] * dt
        out[1][i, t_len:] = y[i, -1] + np.sin(heading[i, -1]) * speed[i, -1] * dt
        out[2][i, t_len:], out[3][i, t_len:], out[4][i, t_len:] = heading[i, -1], speed[i, -1], True
    return out


def _expert_poses(scene: Scene, steps_after: int) -> np.ndarray:
    """The expert's rear-axle poses (16 + steps_after, 3) from -1.5 s at 10 Hz: the logged history, its 8 future poses
    interpolated between the 0.5 s samples, then constant velocity along its last heading."""
    ego = scene.ego
    past = np.asarray(ego.history_pose, dtype=np.float64)
    if len(past) < AGENT_T0_INDEX + 1:
        past = np.vstack([np.repeat(past[:1], AGENT_T0_INDEX + 1 - len(past), axis=0), past])
    future = ego.future_poses if ego.future_poses is not None else np.zeros((C.TRAJECTORY_NUM_POSES, 3))
    knots = np.vstack([ego.current_pose[None], relative_to_absolute_poses(ego.current_pose, future)])
    t_knots = np.arange(len(knots)) * C.TRAJECTORY_INTERVAL_S
    t = np.arange(1, steps_after + 1) * C.SIM_DT_S
    inside = np.minimum(t, t_knots[-1])
    heading = np.unwrap(knots[:, 2])
    xy = np.column_stack([np.interp(inside, t_knots, knots[:, 0]), np.interp(inside, t_knots, knots[:, 1])])
    last_v = (knots[-1, :2] - knots[-2, :2]) / C.TRAJECTORY_INTERVAL_S
    xy += np.maximum(t - t_knots[-1], 0.0)[:, None] * last_v[None]
    return np.vstack([past, np.column_stack([xy, np.interp(inside, t_knots, heading)])])


def extrapolated_world(scene: Scene, horizon_s: float) -> DriveWorld:
    """A world from ``scene`` alone (see the module); its log starts at the scene's -1.5 s (``k0`` = 15)."""
    steps = world_steps(horizon_s)
    agents = scene.agents
    extra = AGENT_T0_INDEX + steps + 1 - agents.x.shape[1]
    x, y, heading, speed, valid = _continue_tracks(
        agents.x, agents.y, agents.heading, agents.speed, agents.valid, extra
    )
    ego_pose = _expert_poses(scene, steps)
    ego_speed = np.linalg.norm(np.gradient(ego_pose[:, :2], C.SIM_DT_S, axis=0), axis=1)
    lights = scene.traffic_lights
    light_states = np.array(
        [light.states_at_steps(np.arange(-AGENT_T0_INDEX, steps + 1)) for light in lights], dtype=np.int8
    ).reshape(len(lights), AGENT_T0_INDEX + steps + 1)
    tracks = WorldTracks(
        ids=agents.ids,
        types=agents.types,
        length_m=agents.length_m,
        width_m=agents.width_m,
        x=x,
        y=y,
        heading=heading,
        speed=speed,
        valid=valid,
        times_s=(np.arange(AGENT_T0_INDEX + steps + 1) - AGENT_T0_INDEX) * C.SIM_DT_S,
        ego_pose=ego_pose,
        ego_velocity=np.column_stack([ego_speed, np.zeros_like(ego_speed)]),
        ego_acceleration=np.zeros((len(ego_pose), 2)),
        ego_crashed=np.zeros(len(ego_pose), bool),
        light_ids=tuple(light.id for light in lights),
        light_lane_ids=tuple(light.lane_ids for light in lights),
        light_states=light_states,
    )
    return DriveWorld(
        EXTRAPOLATED, tracks, AGENT_T0_INDEX, scene.map, None, scene.ego.driving_command, logged_until=agents.x.shape[1]
    )
