"""The agent interface, close to NAVSIM's ``AbstractAgent`` so a NAVSIM agent ports in minutes.

An agent has a name, declares the sensors it needs, is initialised once per worker (load weights there) and maps an
:class:`AgentInput` to a :class:`~evalkit.core.types.Trajectory`: 8 rear-axle poses at 0.5 s in the ego frame of
the current pose (x forward [m], y left [m], heading [rad]). As in NAVSIM, a plain agent is called
``compute_trajectory(agent_input)`` and only a privileged one (``requires_scene = True``)
``compute_trajectory(agent_input, scene)`` with the full :class:`~evalkit.core.scene.Scene` (:func:`call_agent`).
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from evalkit.core.frames import absolute_to_relative_poses, rotate_to_body
from evalkit.core.scene import Scene
from evalkit.core.sensors.camera import MultiViewFrame
from evalkit.core.types import DrivingCommand, Trajectory

HISTORY_FRAMES = 4
"""NAVSIM's agent history: 4 frames at 2 Hz (-1.5, -1.0, -0.5, 0 s)."""


@dataclass(frozen=True)
class SensorConfig:
    """Which cameras an agent reads and for how many of the history frames (newest last)."""

    cameras: tuple[str, ...] = ()
    history_frames: int = 1

    @staticmethod
    def no_sensors() -> SensorConfig:
        return SensorConfig((), 0)


@dataclass(frozen=True)
class EgoStatus:
    """One history frame, expressed in the ego frame of the *current* pose (rear axle)."""

    pose: np.ndarray
    """(3,) x [m], y [m], heading [rad] relative to the current pose."""
    velocity: np.ndarray
    """(2,) [m/s] in this frame's own body frame (longitudinal, lateral)."""
    acceleration: np.ndarray
    """(2,) [m/s^2] in this frame's own body frame."""
    driving_command: np.ndarray
    """(4,) one-hot (left, straight, right, unknown)."""


@dataclass(frozen=True)
class AgentInput:
    ego_statuses: tuple[EgoStatus, ...]
    """The 4 history frames at 2 Hz, oldest first; the last one is the current frame (pose zero)."""
    cameras: tuple[MultiViewFrame, ...] = ()
    """Per requested history frame (oldest first, 2 Hz, the last is now) the multiview camera frame (RGB, ego-frame
    points, validity per view); empty for agents whose sensor config names no cameras."""
    command: DrivingCommand = DrivingCommand.UNKNOWN

    @property
    def current(self) -> EgoStatus:
        return self.ego_statuses[-1]


def agent_input_from_scene(scene: Scene, cameras: tuple[MultiViewFrame, ...] = ()) -> AgentInput:
    """The ego statuses an agent may see: history at 2 Hz, nothing of the future; ``cameras`` as rendered."""
    ego = scene.ego
    idx = np.arange(len(ego.history_pose) - 1, -1, -5)[:HISTORY_FRAMES][::-1]
    current = ego.current_pose
    rel = absolute_to_relative_poses(current, ego.history_pose[idx])
    command = ego.driving_command.one_hot
    statuses = tuple(
        EgoStatus(rel[j], ego.history_velocity[i].copy(), ego.history_acceleration[i].copy(), command)
        for j, i in enumerate(idx)
    )
    return AgentInput(statuses, tuple(cameras), ego.driving_command)


class Agent(ABC):
    """Subclass this, or anything with the same methods (``evalkit`` checks the methods, not the class)."""

    requires_scene: bool = False

    @abstractmethod
    def name(self) -> str: ...

    def sensor_config(self) -> SensorConfig:
        return SensorConfig.no_sensors()

    def initialize(self) -> None:  # noqa: B027 - an optional hook: most agents load nothing
        """Called once per worker before the first scene: load weights here."""

    @abstractmethod
    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        """The plan from ``agent_input``; ``scene`` is given only to a privileged agent (``requires_scene``)."""


def _required_positional(method) -> int:
    """How many positional arguments a bound method cannot do without (``*args`` takes any number: 0)."""
    try:
        params = inspect.signature(method).parameters.values()
    except (TypeError, ValueError):  # a C callable with no signature: call it as NAVSIM would
        return 1
    kinds = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return sum(1 for p in params if p.kind in kinds and p.default is inspect.Parameter.empty)


def call_agent(agent, agent_input: AgentInput, scene: Scene | None = None):
    """``agent.compute_trajectory`` called as NAVSIM calls it: ``(agent_input, scene)`` for a privileged agent
    (``requires_scene = True``), ``(agent_input)`` for every other one, so an agent written with NAVSIM's
    one-argument signature works. A plain agent whose signature still requires a second argument (evalkit's form
    before 0.2, ``def compute_trajectory(self, agent_input, scene)``) gets ``None`` there."""
    if getattr(agent, "requires_scene", False):
        return agent.compute_trajectory(agent_input, scene)
    method = agent.compute_trajectory
    if _required_positional(method) >= 2:
        return method(agent_input, None)
    return method(agent_input)


__all__ = ["Agent", "AgentInput", "EgoStatus", "SensorConfig", "agent_input_from_scene", "call_agent", "rotate_to_body"]
