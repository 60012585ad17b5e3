"""The (value, valid) result of one sub-metric for one proposal, with its evidence (Waymax style)."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class MetricResult:
    name: str
    value: float
    valid: bool = True
    """False when the metric could not be computed (e.g. EC without a previous frame); ``value`` is then NaN."""
    first_step: int | None = None
    """The first failing simulation step (0 ... 40, 0.1 s each), if the metric failed."""
    object_id: str | None = None
    """The object responsible for the failure, where there is one."""
    detail: str = ""
    evidence: dict = field(default_factory=dict, compare=False)
    """The numbers behind the verdict, where a metric has them: HC's six filtered signals and EC's four RMS values
    with their limits (see :mod:`evalkit.metrics.comfort`). Kept in memory for the API; not written to result files."""


def invalid(name: str, reason: str) -> MetricResult:
    return MetricResult(name, float("nan"), False, detail=reason)
