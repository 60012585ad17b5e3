"""Helpers for laying out highway-env lanes (highway-env's y-down frame: positive lateral is right of travel)."""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import CircularLane, LineType, StraightLane

SOLID, DASHED, NO_LINE = LineType.CONTINUOUS_LINE, LineType.STRIPED, LineType.NONE
"""highway-env's lane-edge markings (left, right) as the generators write them."""


def unit(angle: float) -> np.ndarray:
    return np.array([np.cos(angle), np.sin(angle)])


def right_of(direction: np.ndarray) -> np.ndarray:
    """The unit vector to the right of travel in highway-env's frame (its ``direction_lateral``)."""
    return np.array([-direction[1], direction[0]])


def straight(start, end, width=4.0, speed_limit=20.0, lines=(DASHED, DASHED)) -> StraightLane:
    return StraightLane(
        np.asarray(start, float), np.asarray(end, float), width=width, line_types=lines, speed_limit=speed_limit
    )


def arc(
    center, radius, p_start, p_end, right_turn: bool, width=4.0, speed_limit=10.0, lines=(NO_LINE, NO_LINE)
) -> CircularLane:
    """A circular lane from ``p_start`` to ``p_end`` around ``center``; a right turn (on screen) increases the phase."""
    center = np.asarray(center, float)
    phi0 = float(np.arctan2(*(np.asarray(p_start) - center)[::-1]))
    phi1 = float(np.arctan2(*(np.asarray(p_end) - center)[::-1]))
    sweep = (phi1 - phi0) % (2 * np.pi) if right_turn else -((phi0 - phi1) % (2 * np.pi))
    return CircularLane(
        center, radius, phi0, phi0 + sweep, clockwise=right_turn, width=width, line_types=lines, speed_limit=speed_limit
    )


def annulus_ring(inner: float, outer: float, num: int = 64) -> np.ndarray:
    """A simple ring (keyhole cut) tracing an annulus: the outer circle, then the inner one backwards."""
    t = np.linspace(0.0, 2 * np.pi, num + 1)
    outer_pts = outer * np.column_stack([np.cos(t), np.sin(t)])
    inner_pts = inner * np.column_stack([np.cos(t[::-1]), np.sin(t[::-1])])
    return np.vstack([outer_pts, inner_pts])


def rectangle(cx: float, cy: float, half_x: float, half_y: float) -> np.ndarray:
    return np.array(
        [[cx - half_x, cy - half_y], [cx + half_x, cy - half_y], [cx + half_x, cy + half_y], [cx - half_x, cy + half_y]]
    )
