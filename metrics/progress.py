"""EP: ego progress along PDM-Closed's centreline (§2.5), raw and normalised."""

from __future__ import annotations

import numpy as np

from evalkit.core.geometry import project_to_polyline
from evalkit.metrics.result import MetricResult

PROGRESS_DISTANCE_THRESHOLD_M = 5.0


def raw_progress(coords: np.ndarray, centerline: np.ndarray) -> np.ndarray:
    """(P,) metres gained along the centreline by the box centre from t = 0 to t = 4 s, clipped at 0."""
    start = project_to_polyline(coords[:, 0, 4, :], centerline)[0]
    end = project_to_polyline(coords[:, -1, 4, :], centerline)[0]
    return np.maximum(0.0, end - start)


def normalised_progress(
    progress_m: float, reference: list[tuple[float, float]], threshold_m: float = PROGRESS_DISTANCE_THRESHOLD_M
) -> MetricResult:
    """EP of a proposal with raw progress ``progress_m`` given (raw progress, multiplier product) of every
    proposal in the batch (the agent's own included). The normaliser is max(progress x product): a reference
    with an infraction counts at a fraction of its progress (a NAVSIM quirk), and below 5 m every EP is 1."""
    normaliser = max(p * m for p, m in reference)
    if normaliser > threshold_m:
        return MetricResult(
            "ep", float(np.clip(progress_m / normaliser, 0.0, 1.0)), detail=f"{progress_m:.2f} m of {normaliser:.2f} m"
        )
    return MetricResult("ep", 1.0, detail=f"normaliser {normaliser:.2f} m <= {threshold_m} m")


def masked_progress(progress_m: float, product: float, pool: list[tuple[float, float]]) -> MetricResult:
    """NAVSIM v1.1's EP (PDMS): each proposal's progress counts only at its own multiplier product (NC x DAC), so an
    agent with an infraction gets EP 0 (navsim #56, changed in v2); the normaliser is the best masked progress of
    ``pool`` (the agent and the reference), and at or below 5 m EP is 1, or 0 for a proposal whose product is 0."""
    normaliser = max(p * m for p, m in pool)
    if normaliser > PROGRESS_DISTANCE_THRESHOLD_M:
        return MetricResult(
            "ep", float(progress_m * product / normaliser), detail=f"{progress_m * product:.2f} m of {normaliser:.2f} m"
        )
    return MetricResult(
        "ep",
        0.0 if product == 0.0 else 1.0,
        detail=f"normaliser {normaliser:.2f} m <= {PROGRESS_DISTANCE_THRESHOLD_M} m",
    )
