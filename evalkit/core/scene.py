"""The scene: everything NAVSIM's metrics and the agents need about one moment of one log.

All positions are in the evalkit **world** frame (metres, z-up, see :mod:`evalkit.core.frames`), headings in
radians, speeds in m/s. Time axes are fixed:

* agent tracks: 10 Hz from -1.5 s to +4.0 s, 56 samples, t = 0 at index :data:`AGENT_T0_INDEX`;
* ego history: 10 Hz from -1.5 s to 0 s, 16 samples (the last one is the current state); a log with a shorter past
  holds fewer (1 to 15, still ending at 0 s); a scene with just the current sample has no past (HC = 1, as NAVSIM
  without a past trajectory);
* traffic lights: 2 Hz from -1.5 s to +4.0 s, 12 samples, t = 0 at index :data:`LIGHT_T0_INDEX` (as NAVSIM's
  metric cache holds them), or 10 Hz on the agent tracks' 56 samples for logs that have them;
* the logged expert future: 8 rear-axle poses at 0.5 s in the ego frame of the current pose.

The on-disk format (JSON + NPZ) lives in :mod:`evalkit.scenarios.schema`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from evalkit.core.constants import (
    EGO_LENGTH_M,
    EGO_REAR_AXLE_TO_CENTER_M,
    EGO_WIDTH_M,
    HISTORY_NUM_STEPS,
    NUM_SIM_STEPS,
    SIM_DT_S,
    TRAFFIC_LIGHT_DT_S,
)
from evalkit.core.geometry import lane_polygon
from evalkit.core.tracks import Tracks
from evalkit.core.types import DrivingCommand, TrafficLightState

AGENT_T0_INDEX = HISTORY_NUM_STEPS
AGENT_NUM_SAMPLES = HISTORY_NUM_STEPS + 1 + NUM_SIM_STEPS
EGO_HISTORY_NUM_SAMPLES = HISTORY_NUM_STEPS + 1
LIGHT_T0_INDEX = 3
LIGHT_NUM_SAMPLES = 12


def agent_times_s() -> np.ndarray:
    """Sample times [s] of agent tracks relative to the scene's t = 0."""
    return (np.arange(AGENT_NUM_SAMPLES) - AGENT_T0_INDEX) * SIM_DT_S


def light_times_s() -> np.ndarray:
    """Sample times [s] of traffic-light states relative to the scene's t = 0."""
    return (np.arange(LIGHT_NUM_SAMPLES) - LIGHT_T0_INDEX) * TRAFFIC_LIGHT_DT_S


class PolygonKind(str, Enum):
    ROADBLOCK = "roadblock"
    INTERSECTION = "intersection"
    CARPARK = "carpark"
    CROSSWALK = "crosswalk"
    DRIVABLE_AREA = "drivable_area"
    """Drivable surface a map gives without roadblocks (Argoverse 2's drivable areas): drivable for DAC like a
    roadblock, and nothing else."""


DRIVABLE_KINDS = (PolygonKind.ROADBLOCK, PolygonKind.INTERSECTION, PolygonKind.CARPARK, PolygonKind.DRIVABLE_AREA)
"""The polygons whose union is the drivable area (lane connectors alone are not drivable, docs/spec.md §1.6)."""


class LaneDirection(str, Enum):
    FORWARD = "forward"
    """Traffic flows from the first centreline point to the last."""
    BIDIRECTIONAL = "bidirectional"


class SceneRole(str, Enum):
    """Where a scene sits in its split (``docs/spec.md`` §4.1)."""

    SINGLE = "single"
    """A navtest / navtrain frame; EC pairs it with ``previous_token`` when set."""
    PREVIOUS = "previous"
    """The real frame 0.5 s before a scored frame, used for EC."""
    ORIGINAL = "original"
    """Stage 1 of a two-stage group (human filter applies)."""
    SYNTHETIC_NOW = "synthetic_now"
    """Stage 2: the world 4.0 s into one follow-up rollout of the original scene."""
    SYNTHETIC_PREV = "synthetic_prev"
    """Stage 2: the same rollout 0.5 s earlier (3.5 s)."""


@dataclass(frozen=True)
class Lane:
    """A lane or a lane connector (a lane through an intersection or roundabout)."""

    id: str
    centerline: np.ndarray
    """(P, 2) world [m], P >= 2, in the direction of travel."""
    width_m: float
    speed_limit_mps: float
    is_connector: bool
    roadblock_id: str
    """Lanes side by side with the same travel direction share a roadblock (NAVSIM's ROADBLOCK / connector)."""
    successors: tuple[str, ...] = ()
    predecessors: tuple[str, ...] = ()
    left_neighbor: str | None = None
    right_neighbor: str | None = None
    direction: LaneDirection = LaneDirection.FORWARD
    polygon: np.ndarray | None = None
    """(P, 2) world [m], P >= 3: the lane's own outline (NAVSIM's lane polygon), when the map has one. Without it
    the lane's area is the centreline swept by ``width_m`` (:func:`lane_ring`)."""


def lane_ring(lane: Lane) -> np.ndarray:
    """The lane's area as a ring (P, 2) in the world frame [m]: its given polygon, else centreline +- width / 2."""
    if lane.polygon is not None:
        return np.asarray(lane.polygon, dtype=np.float64)
    return lane_polygon(lane.centerline, lane.width_m)


@dataclass(frozen=True)
class MapPolygon:
    id: str
    kind: PolygonKind
    ring: np.ndarray
    """(P, 2) world [m], P >= 3, a simple polygon; not closed (the last point is not the first repeated)."""


@dataclass(frozen=True)
class SceneMap:
    lanes: tuple[Lane, ...]
    polygons: tuple[MapPolygon, ...]
    route_lane_ids: tuple[str, ...]
    """Lanes and connectors on the ego's route: every lane of the route's roadblocks."""

    def lane(self, lane_id: str) -> Lane:
        for lane in self.lanes:
            if lane.id == lane_id:
                return lane
        raise KeyError(lane_id)


@dataclass(frozen=True)
class TrafficLight:
    id: str
    lane_ids: tuple[str, ...]
    """The lane connectors this light governs."""
    states: np.ndarray
    """int8 :class:`~evalkit.core.types.TrafficLightState`: (12,) at 2 Hz over :func:`light_times_s`, or (56,) at
    10 Hz over :func:`agent_times_s`."""

    def __post_init__(self):
        if len(self.states) not in (LIGHT_NUM_SAMPLES, AGENT_NUM_SAMPLES):
            raise ValueError(
                f"traffic light {self.id!r}: expected {LIGHT_NUM_SAMPLES} states at 2 Hz or "
                f"{AGENT_NUM_SAMPLES} at 10 Hz, got {len(self.states)}"
            )

    @property
    def is_10hz(self) -> bool:
        return len(self.states) == AGENT_NUM_SAMPLES

    def states_at_steps(self, steps: np.ndarray | int) -> np.ndarray:
        """States at simulation steps (0.1 s each from t = 0; negative into the past), clipped to the logged span.
        2 Hz states hold for the 5 steps from their sample on (NAVSIM's ``_interpolate_traffic_light_status``)."""
        steps = np.asarray(steps)
        if self.is_10hz:
            idx = AGENT_T0_INDEX + steps
        else:
            idx = LIGHT_T0_INDEX + np.floor_divide(steps, round(TRAFFIC_LIGHT_DT_S / SIM_DT_S))
        return self.states[np.clip(idx, 0, len(self.states) - 1)]

    def state_at_step(self, step: int) -> TrafficLightState:
        """The state at one simulation step (see :meth:`states_at_steps`)."""
        return TrafficLightState(int(self.states_at_steps(step)))


@dataclass(frozen=True)
class AgentTracks(Tracks):
    """A scene's background objects: :class:`Tracks` (N, 56) over :func:`agent_times_s` in the world frame;
    ``valid`` marks observed samples."""

    @property
    def num_agents(self) -> int:
        return len(self.ids)

    @staticmethod
    def empty() -> AgentTracks:
        z = np.zeros((0, AGENT_NUM_SAMPLES))
        return AgentTracks((), (), np.zeros(0), np.zeros(0), z, z.copy(), z.copy(), z.copy(), z.astype(bool))


@dataclass(frozen=True)
class EgoFootprint:
    """The scored ego box: its length and width [m] and where its centre lies ahead of the rear axle [m] (the poses
    are the rear axle's). The tracker's dynamics stay NAVSIM's Pacifica (wheelbase 3.089 m) whatever the box."""

    length_m: float = EGO_LENGTH_M
    width_m: float = EGO_WIDTH_M
    rear_axle_to_center_m: float = EGO_REAR_AXLE_TO_CENTER_M

    @property
    def half_length_m(self) -> float:
        return self.length_m / 2.0

    @property
    def half_width_m(self) -> float:
        return self.width_m / 2.0

    @property
    def rear_axle_to_front_m(self) -> float:
        return self.rear_axle_to_center_m + self.length_m / 2.0

    @property
    def is_default(self) -> bool:
        return self == PACIFICA


PACIFICA = EgoFootprint()
"""NAVSIM's ego: the Chrysler Pacifica of nuPlan, 5.176 x 2.297 m, its centre 1.461 m ahead of the rear axle."""


@dataclass(frozen=True)
class EgoLog:
    """The ego's log at the rear axle: history up to t = 0 and the expert ("human") future."""

    history_pose: np.ndarray
    """(16, 3) world (x [m], y [m], heading [rad]) at -1.5 ... 0 s; the last row is the current pose. A log with a
    shorter past holds P < 16 rows at 10 Hz ending at 0 s (HC then reads what it holds,
    :func:`~evalkit.metrics.comfort.history_series`); a scene without a past holds only the current row (1, 3) (and
    (1, 2) velocity and acceleration): see :attr:`has_history`."""
    history_velocity: np.ndarray
    """(P, 2) [m/s] in the ego body frame of each sample (longitudinal, lateral)."""
    history_acceleration: np.ndarray
    """(P, 2) [m/s^2] in the ego body frame of each sample."""
    future_poses: np.ndarray | None
    """(8, 3) logged expert poses at 0.5 ... 4.0 s in the ego rear-axle frame of the current pose; None only in a
    scene built for scoring whose log has no expert future (the human filter then needs the human's states given,
    :func:`evalkit.metrics.api.score_rollout`)."""
    driving_command: DrivingCommand
    footprint: EgoFootprint = PACIFICA
    """The scored box (the logged vehicle's where the source gives it; NAVSIM's Pacifica otherwise)."""

    @property
    def current_pose(self) -> np.ndarray:
        return self.history_pose[-1]

    @property
    def has_history(self) -> bool:
        """Whether the full 1.5 s past is logged (HC needs it; without it NAVSIM sets HC = 1, §2.8)."""
        return len(self.history_pose) == EGO_HISTORY_NUM_SAMPLES


@dataclass(frozen=True)
class SceneIdentity:
    token: str
    log_id: str
    timestamp_us: int
    """Microseconds since the start of the log."""
    family: str
    difficulty: str
    split: str
    role: SceneRole
    original_token: str | None = None
    """Two-stage: the stage-1 original scene this scene belongs to (None for the original itself)."""
    previous_token: str | None = None
    """The scene 0.5 s earlier on the same log or rollout (EC pairs), if any."""
    followup_tokens: tuple[tuple[str, str], ...] = ()
    """Original scenes only: the (synthetic_now, synthetic_prev) token pairs of stage 2."""
    tags: tuple[str, ...] = ()
    recorded: bool = False
    """The objects' tracks are a measured log (imported recorded driving), not a simulated world's: their positions
    and speeds jitter, and reactive traffic treats them by the recorded-log rules (:mod:`evalkit.core.traffic`)."""


@dataclass(frozen=True)
class Scene:
    identity: SceneIdentity
    map: SceneMap
    traffic_lights: tuple[TrafficLight, ...]
    agents: AgentTracks
    ego: EgoLog
    extras: dict = field(default_factory=dict, compare=False)
    """Free-form JSON metadata (generator parameters, seeds); never read by the metrics."""

    @property
    def token(self) -> str:
        return self.identity.token


def read_only(value):
    """``value`` (a scene or any part of one) with every array in it made read-only, in place, and returned: a
    planner handed the scene can read it but not change what is then scored."""
    if isinstance(value, np.ndarray):
        value.setflags(write=False)
    elif isinstance(value, (tuple, list)):
        for item in value:
            read_only(item)
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        for f in dataclasses.fields(value):
            read_only(getattr(value, f.name))
    return value
