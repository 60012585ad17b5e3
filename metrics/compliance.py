"""DAC (§2.2), DDC (§2.3), TLC (§2.4) and LK (§2.7)."""

from __future__ import annotations

import math

import numpy as np

from evalkit.core import constants as C
from evalkit.core.geometry import point_polyline_distance
from evalkit.metrics.context import Observation
from evalkit.metrics.flags import EgoAreaFlags
from evalkit.metrics.result import MetricResult
from evalkit.metrics.shapes import boxes_intersect_ring

DDC_HORIZON_STEPS = int(1.0 / C.SIM_DT_S)  # 10: the window holds 11 displacement terms (a NAVSIM quirk)
DDC_COMPLIANCE_M = 2.0
DDC_VIOLATION_M = 6.0
LK_DEVIATION_M = 0.5
LK_RUN_STEPS = math.ceil(2.0 / C.SIM_DT_S)  # 20


def _first(mask: np.ndarray) -> int | None:
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def drivable_area_compliance(flags: EgoAreaFlags) -> list[MetricResult]:
    """DAC: 0 if a box corner leaves the drivable area at any step 0 ... 40."""
    return [
        MetricResult("dac", 0.0, True, _first(row), None, "corner off the drivable area")
        if row.any()
        else MetricResult("dac", 1.0)
        for row in flags.non_drivable_area
    ]


def driving_direction_compliance(coords: np.ndarray, flags: EgoAreaFlags) -> list[MetricResult]:
    """DDC: the largest distance [m] driven against traffic (centre off every on-route lane, outside intersections)
    within any 11-step window: < 2 m gives 1, < 6 m gives 0.5, else 0."""
    center = coords[..., 4, :]
    disp = np.zeros(center.shape[:2])
    disp[:, 1:] = np.linalg.norm(np.diff(center, axis=1), axis=-1)
    disp = np.where(flags.oncoming_traffic & ~flags.center_in_intersection, disp, 0.0)
    csum = np.concatenate([np.zeros((disp.shape[0], 1)), np.cumsum(disp, axis=1)], axis=1)
    t = np.arange(disp.shape[1])
    window = csum[:, t + 1] - csum[:, np.maximum(0, t - DDC_HORIZON_STEPS)]
    out = []
    for row in window:
        worst = float(row.max())
        if worst < DDC_COMPLIANCE_M:
            out.append(MetricResult("ddc", 1.0, detail=f"max {worst:.2f} m against traffic"))
            continue
        value = 0.5 if worst < DDC_VIOLATION_M else 0.0
        out.append(
            MetricResult(
                "ddc", value, True, _first(row >= DDC_COMPLIANCE_M), None, f"max {worst:.2f} m against traffic"
            )
        )
    return out


def traffic_light_compliance(coords: np.ndarray, obs: Observation) -> list[MetricResult]:
    """TLC: 0 if the ego box touches an on-route connector polygon while its light is red (t = 0 included)."""
    corners = coords[..., :4, :]
    out = []
    for p in range(corners.shape[0]):
        result = MetricResult("tlc", 1.0)
        first = None
        for j, ring in enumerate(obs.red_light_rings):
            steps = np.flatnonzero(obs.red_light_active[j])
            if not len(steps):
                continue
            hit = boxes_intersect_ring(corners[p, steps], ring)
            if hit.any() and (first is None or steps[hit][0] < first):
                first = int(steps[hit][0])
        if first is not None:
            result = MetricResult("tlc", 0.0, True, first, None, "inside a red connector")
        out.append(result)
    return out


def lane_keeping(
    coords: np.ndarray, flags: EgoAreaFlags, centerline: np.ndarray, deviation_m: float = LK_DEVIATION_M
) -> list[MetricResult]:
    """LK: 0 once the centre has been more than ``deviation_m`` (0.5 m) from the centreline for 20 consecutive samples;
    samples inside an intersection are skipped (neither counted nor resetting the run)."""
    num_p, num_t = coords.shape[:2]
    dev = point_polyline_distance(coords[:, :, 4, :].reshape(-1, 2), centerline).reshape(num_p, num_t)
    out = []
    for p in range(num_p):
        kept = np.flatnonzero(~flags.center_in_intersection[p])  # steps that count, in order
        beyond = (dev[p, kept] > deviation_m).astype(np.int64)
        result = MetricResult("lk", 1.0, detail=f"max deviation {dev[p].max():.2f} m")
        if len(beyond) >= LK_RUN_STEPS:
            runs = np.convolve(beyond, np.ones(LK_RUN_STEPS, dtype=np.int64), mode="valid")
            full = np.flatnonzero(runs == LK_RUN_STEPS)
            if len(full):
                step = int(kept[full[0] + LK_RUN_STEPS - 1])
                result = MetricResult("lk", 0.0, True, step, None, f"{LK_RUN_STEPS} samples beyond {deviation_m} m")
        out.append(result)
    return out
