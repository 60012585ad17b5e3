"""One recorded log as every reader returns it, before it is cut into scenes: the ego's rear-axle track, the other
objects' boxes, the full map and the lights, all on one 10 Hz time axis in the evalkit world frame."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evalkit.core.constants import SIM_DT_S
from evalkit.core.scene import PACIFICA, EgoFootprint, Lane, MapPolygon
from evalkit.core.tracks import Tracks
from evalkit.core.types import AgentType

DEFAULT_SIZE_M = {
    AgentType.VEHICLE: (4.5, 1.9),
    AgentType.PEDESTRIAN: (0.7, 0.7),
    AgentType.BICYCLE: (1.8, 0.7),
    AgentType.TRAFFIC_CONE: (0.5, 0.5),
    AgentType.BARRIER: (2.0, 0.6),
    AgentType.CZONE_SIGN: (0.6, 0.6),
    AgentType.GENERIC_OBJECT: (1.0, 1.0),
}
"""(length, width) [m] of an object whose source gives no size (Argoverse 2 Motion Forecasting has none): a mid-size
car, a walking person, a bicycle with rider, and the built-in scenes' static objects."""
BUS_SIZE_M = (12.0, 2.6)
"""A city bus, for sources that say "bus" and give no size."""
ARGO_FUSION = EgoFootprint(length_m=4.872, width_m=1.852, rear_axle_to_center_m=1.425)
"""Argoverse 2's data vehicle, a 2nd-generation Ford Fusion Hybrid (Ford's figures: 4,872 mm long, 1,852 mm wide
without mirrors, 2,850 mm wheelbase); the data gives no size for it. The box's centre is put half a wheelbase ahead
of the rear axle (equal front and rear overhangs: Ford gives neither)."""


@dataclass(frozen=True)
class RecordedLight:
    id: str
    lane_ids: tuple[str, ...]
    """The lanes (connectors) the light governs."""
    states: np.ndarray
    """(T,) int8 :class:`~evalkit.core.types.TrafficLightState` on the log's 10 Hz axis."""


@dataclass(frozen=True)
class RecordedLog:
    source: str
    """The reader: ``av2``, ``av2-sensor`` or ``commonroad``."""
    log_id: str
    ego_id: str
    """The source's id of the track that is the ego."""
    times_s: np.ndarray
    """(T,) 0, 0.1, ... [s] from the log's first sample."""
    ego_pose: np.ndarray
    """(T, 3) rear axle, world (x [m], y [m], heading [rad])."""
    ego_valid: np.ndarray
    """(T,) where the ego is observed."""
    ego_velocity: np.ndarray | None
    """(T, 2) world [m/s] where the source logs it, else None (derived from the poses)."""
    objects: Tracks
    """(N, T) the other objects' boxes (centres), world; 0 where not valid."""
    lanes: tuple[Lane, ...]
    polygons: tuple[MapPolygon, ...]
    lights: tuple[RecordedLight, ...] = ()
    ego_footprint: EgoFootprint = PACIFICA
    """The logged ego vehicle's box, the one its scenes are scored with (NAVSIM's Pacifica where unknown)."""
    notes: tuple[str, ...] = ()
    """What the source lacks and the rule that stood in (no lights, default sizes, no speed limits ...)."""
    source_files: tuple[str, ...] = ()
    extras: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        t = len(self.times_s)
        if not np.allclose(self.times_s, np.arange(t) * SIM_DT_S):
            raise ValueError(f"{self.log_id}: times_s must be the 10 Hz axis 0, 0.1, ... [s]")
        for name, arr, shape in (
            ("ego_pose", self.ego_pose, (t, 3)),
            ("ego_valid", self.ego_valid, (t,)),
            ("objects.x", self.objects.x, (self.objects.num_objects, t)),
        ):
            if np.shape(arr) != shape:
                raise ValueError(f"{self.log_id}: {name}: expected shape {shape}, got {np.shape(arr)}")

    @property
    def num_samples(self) -> int:
        return len(self.times_s)


def object_tracks(rows: list[dict], num_samples: int) -> Tracks:
    """Tracks on a 10 Hz axis of ``num_samples`` from one dict per object: ``id``, ``type`` (an AgentType),
    ``length_m`` and ``width_m`` (None: :data:`DEFAULT_SIZE_M`), and ``step`` (M,) int, ``x``, ``y``, ``heading``
    (M,) world box centre [m, rad] at those steps; ``speed`` (M,) [m/s] or None (then from the positions)."""
    n = len(rows)
    x, y, heading, speed = (np.zeros((n, num_samples)) for _ in range(4))
    valid = np.zeros((n, num_samples), dtype=bool)
    length, width = np.zeros(n), np.zeros(n)
    for i, row in enumerate(rows):
        steps = np.asarray(row["step"], dtype=int)
        keep = (steps >= 0) & (steps < num_samples)
        steps = steps[keep]
        x[i, steps], y[i, steps] = np.asarray(row["x"], float)[keep], np.asarray(row["y"], float)[keep]
        heading[i, steps] = np.asarray(row["heading"], float)[keep]
        valid[i, steps] = True
        if row.get("speed") is not None:
            speed[i, steps] = np.asarray(row["speed"], float)[keep]
        elif len(steps) > 1:
            speed[i, steps] = _speed_from_positions(steps, x[i, steps], y[i, steps])
        default = BUS_SIZE_M if row.get("bus") else DEFAULT_SIZE_M[row["type"]]
        length[i] = row["length_m"] if row.get("length_m") is not None else default[0]
        width[i] = row["width_m"] if row.get("width_m") is not None else default[1]
    return Tracks(
        tuple(str(r["id"]) for r in rows), tuple(r["type"] for r in rows), length, width, x, y, heading, speed, valid
    )


def _speed_from_positions(steps: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Speed [m/s] at each observed step: central differences of the positions over the observed steps."""
    t = steps * SIM_DT_S
    return np.hypot(np.gradient(x, t), np.gradient(y, t))
