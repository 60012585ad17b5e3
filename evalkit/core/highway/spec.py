"""What a generated world is made of, in highway-env's frame (y-down, see :mod:`evalkit.core.frames`)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from highway_env.road.road import LaneIndex, RoadNetwork

from evalkit.core.types import AgentType, TrafficLightState

Edge = tuple[str, str]


@dataclass(frozen=True)
class EdgeInfo:
    """Map semantics of a highway-env edge (all lanes from node a to node b)."""

    connector: bool = False
    """True for lanes through an intersection or roundabout (NAVSIM's lane connectors)."""
    drivable: bool = True
    """Whether the edge's lanes form a roadblock polygon of the drivable area (connectors never do)."""


@dataclass(frozen=True)
class LightSpec:
    """A signal head: fixed-time plan, green from ``offset_s`` for ``green_s`` s, then yellow, then red."""

    id: str
    edges: tuple[Edge, ...]
    cycle_s: float
    offset_s: float
    green_s: float
    yellow_s: float

    def state(self, t_s: float) -> TrafficLightState:
        phase = (t_s - self.offset_s) % self.cycle_s
        if phase < self.green_s:
            return TrafficLightState.GREEN
        if phase < self.green_s + self.yellow_s:
            return TrafficLightState.YELLOW
        return TrafficLightState.RED


@dataclass(frozen=True)
class VehicleSpec:
    """An IDM/MOBIL vehicle placed on ``lane`` at arc length ``s_m`` (or a parked one when ``stopped``)."""

    lane: LaneIndex
    s_m: float
    speed_mps: float
    target_speed_mps: float
    destination: str | None = None
    lane_change: bool = True
    stopped: bool = False
    spawn_time_s: float = 0.0
    length_m: float = 5.0
    width_m: float = 2.0
    speed_schedule: tuple[tuple[float, float], ...] = ()
    """(time [s], target speed [m/s]) switches, for stop-and-go leaders."""
    forced_lane_change: tuple[float, LaneIndex] | None = None
    """(time [s], target lane): a scripted lane change (cut-ins)."""


@dataclass(frozen=True)
class PedestrianSpec:
    start: tuple[float, float]
    velocity_mps: tuple[float, float]
    start_time_s: float
    end_time_s: float
    kind: AgentType = AgentType.PEDESTRIAN
    size_m: tuple[float, float] = (0.7, 0.7)


@dataclass(frozen=True)
class StaticSpec:
    kind: AgentType
    position: tuple[float, float]
    heading: float
    length_m: float
    width_m: float


@dataclass(frozen=True)
class ExpertSpec:
    """The logged ego: a competent IDM/MOBIL driver with optional human errors."""

    lane: LaneIndex
    s_m: float
    speed_mps: float
    target_speed_mps: float
    destination: str
    lane_change: bool = False
    runs_late_amber: bool = False
    """Treats yellow as green, so the light may turn red while it is inside the connector (TLC 0 for the human)."""
    corner_cut_m: float = 0.0
    """Lateral offset [m] towards the inside of curved lanes (LK / multiple-lanes errors)."""


@dataclass
class WorldSpec:
    """A generated world: a road network, its semantics, and everything placed on it."""

    family: str
    difficulty: str
    network: RoadNetwork
    edges: dict[Edge, EdgeInfo]
    expert: ExpertSpec
    vehicles: list[VehicleSpec] = field(default_factory=list)
    pedestrians: list[PedestrianSpec] = field(default_factory=list)
    statics: list[StaticSpec] = field(default_factory=list)
    lights: list[LightSpec] = field(default_factory=list)
    intersections: list[np.ndarray] = field(default_factory=list)
    carparks: list[np.ndarray] = field(default_factory=list)
    crosswalks: list[np.ndarray] = field(default_factory=list)
    route_edges: list[Edge] = field(default_factory=list)
    """The ego's route as edges; every lane of these edges is on the route."""
    tags: tuple[str, ...] = ()

    def light_of_edge(self, edge: Edge) -> LightSpec | None:
        for light in self.lights:
            if edge in light.edges:
                return light
        return None
