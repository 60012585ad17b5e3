"""The closed-loop score (CLS, :data:`evalkit.metrics.definition.CLS`) of one whole drive, from its 4 s windows.

A drive of ``H`` seconds is cut into consecutive 4 s windows starting at 0, 4, 8, ... s, and, when ``H`` is not a
multiple of 4, one more window ending at ``H`` (so every simulated step lies in a window; that last window overlaps
the one before it). Each window is scored with the ordinary EPDMS sub-metrics on its 41 executed states, in the
traffic the drive really met, from the drive's own past (HC) and with PDM-Closed planned from the window's start as
EP's normaliser. The drive's score is built from those windows in the spirit of nuPlan's closed-loop score:

* NC, DAC, DDC, TLC - the lowest value of any window: one at-fault collision, one excursion off the drivable area,
  one stretch against the traffic, one red light anywhere in the drive sets the multiplier;
* MP - nuPlan's "ego is making progress" multiplier: 1 when EP is at least :data:`MIN_PROGRESS_RATIO` (0.2), else
  0 (a drive that stands still while PDM-Closed drives on scores 0, however safe);
* EP - the drive's progress along the route centreline [m] (box centre, from the start to the end of the drive)
  over that of PDM-Closed driven closed-loop from the same start in its own reacting world, clipped to [0, 1]; 1
  when the larger of the two is at most 5 m (EPDMS's rule);
* TTC, LK, HC - the mean over the windows;
* CLS = NC x DAC x DDC x TLC x MP x (5 EP + 5 TTC + 2 LK + 2 HC) / 14.

The drive's *windowed EPDMS* is the plain mean of the windows' EPDMS (with EC between the plans made at a window's
start and 0.5 s before it, where the drive re-planned at both).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import project_to_polyline
from evalkit.core.types import StateIndex as S
from evalkit.metrics.definition import CLS
from evalkit.metrics.progress import PROGRESS_DISTANCE_THRESHOLD_M

WINDOW_STEPS = C.NUM_SIM_STEPS
MIN_PROGRESS_RATIO = 0.2
"""nuPlan's ``ego_is_making_progress`` threshold on the progress ratio."""


def window_starts(num_steps: int) -> tuple[int, ...]:
    """The first step of every 4 s window of a drive of ``num_steps`` steps (>= 40) at 10 Hz."""
    if num_steps < WINDOW_STEPS:
        raise ValueError(f"a drive needs at least {WINDOW_STEPS} steps (4 s) for one window, got {num_steps}")
    starts = list(range(0, num_steps - WINDOW_STEPS + 1, WINDOW_STEPS))
    if starts[-1] + WINDOW_STEPS < num_steps:
        starts.append(num_steps - WINDOW_STEPS)
    return tuple(starts)


def drive_progress_m(states: np.ndarray, centerline: np.ndarray) -> float:
    """Metres gained along ``centerline`` (P, 2) world by the ego's box centre from the first to the last of
    ``states`` (T, 11), clipped at 0."""
    heading = states[[0, -1], S.HEADING]
    centre = states[[0, -1]][:, [S.X, S.Y]] + C.EGO_REAR_AXLE_TO_CENTER_M * np.column_stack(
        [np.cos(heading), np.sin(heading)]
    )
    s, _ = project_to_polyline(centre, centerline)
    return float(max(0.0, s[1] - s[0]))


def drive_ep(progress_m: float, reference_progress_m: float | None) -> float:
    """EP of a drive against PDM-Closed's closed-loop drive (None: unknown, the drive is its own normaliser)."""
    normaliser = max(progress_m, reference_progress_m if reference_progress_m is not None else progress_m)
    if normaliser <= PROGRESS_DISTANCE_THRESHOLD_M:
        return 1.0
    return float(np.clip(progress_m / normaliser, 0.0, 1.0))


def drive_values(windows: Sequence[Mapping[str, float]], progress_m: float, reference_progress_m: float | None) -> dict:
    """The drive's CLS sub-metrics from its windows' EPDMS sub-metrics (see the module)."""
    if not windows:
        raise ValueError("a drive's score needs at least one scored window")
    out = {}
    for m in CLS.multipliers[:-1]:
        vals = [w[m] for w in windows if math.isfinite(w[m])]
        out[m] = float(min(vals)) if vals else math.nan
    out["ep"] = drive_ep(progress_m, reference_progress_m)
    out["mp"] = 1.0 if out["ep"] >= MIN_PROGRESS_RATIO else 0.0
    for m in ("ttc", "lk", "hc"):
        vals = [w[m] for w in windows if math.isfinite(w[m])]
        out[m] = float(np.mean(vals)) if vals else math.nan
    return out


def drive_score(values: Mapping[str, float]) -> float:
    return float(CLS.score(values))
