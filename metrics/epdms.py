"""Scoring proposals and assembling a scene's score (``docs/spec.md`` §2-3): EPDMS with NAVSIM's human
filter, or NAVSIM v1.1's PDMS."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from evalkit.core.scene import PACIFICA, EgoFootprint
from evalkit.core.types import StateIndex as S
from evalkit.metrics.collisions import no_at_fault_collisions, time_to_collision
from evalkit.metrics.comfort import history_comfort, simulated_comfort
from evalkit.metrics.compliance import (
    drivable_area_compliance,
    driving_direction_compliance,
    lane_keeping,
    traffic_light_compliance,
)
from evalkit.metrics.context import MapLayers, Observation
from evalkit.metrics.definition import EPDMS, PDMS, MetricDefinition
from evalkit.metrics.flags import ego_area_flags
from evalkit.metrics.progress import masked_progress, normalised_progress, raw_progress
from evalkit.metrics.result import MetricResult
from evalkit.metrics.settings import NOMINAL, MetricSettings
from evalkit.metrics.shapes import ego_coords


@dataclass(frozen=True)
class ProposalScore:
    """Everything but EP's normalisation and EC, for one simulated proposal."""

    metrics: dict[str, MetricResult]
    progress_m: float

    @property
    def multiplier_product(self) -> float:
        """EPDMS's multipliers (NC, DAC, DDC, TLC)."""
        return self.product(EPDMS)

    def product(self, definition: MetricDefinition) -> float:
        return float(np.prod([self.metrics[m].value for m in definition.multipliers]))


def _groups(items: list) -> list[tuple[object, np.ndarray]]:
    """Indices of the proposals sharing each distinct object (by identity), in first-seen order."""
    order: dict[int, tuple[object, list[int]]] = {}
    for i, item in enumerate(items):
        order.setdefault(id(item), (item, []))[1].append(i)
    return [(item, np.array(idx)) for item, idx in order.values()]


def score_proposals(
    states: np.ndarray,
    layers: MapLayers,
    obs: Observation | list[Observation],
    history: np.ndarray | None | list,
    definition: MetricDefinition = EPDMS,
    settings: MetricSettings = NOMINAL,
    footprint: EgoFootprint = PACIFICA,
) -> list[ProposalScore]:
    """Score simulated proposals (P, 41, 11) of an ego box ``footprint`` on one map. ``obs`` is one observation for all proposals or one per
    proposal (the human is scored in the traffic that reacted to it); ``history`` likewise: the 14 HC history
    states, or None for HC = 1 (PDMS reads none: its comfort C is on the simulated states alone). Map-only checks
    run once for the whole batch; only the sub-metrics ``definition`` has are computed."""
    num_p = states.shape[0]
    obs_list = list(obs) if isinstance(obs, (list, tuple)) else [obs] * num_p
    hist_list = list(history) if isinstance(history, list) else [history] * num_p
    coords = ego_coords(states, footprint)
    flags = ego_area_flags(coords, states[..., [S.X, S.Y]], layers)
    per_metric = {
        "dac": drivable_area_compliance(flags),
        "ddc": driving_direction_compliance(coords, flags),
        "lk": lane_keeping(coords, flags, layers.centerline, settings.lk_deviation_m),
    }
    for name in ("nc", "tlc", "ttc"):
        per_metric[name] = [None] * num_p
    for group_obs, idx in _groups(obs_list):
        sub_flags = flags.take(idx)
        for name, results in (
            ("nc", no_at_fault_collisions(states[idx], coords[idx], sub_flags, group_obs, footprint)),
            ("tlc", traffic_light_compliance(coords[idx], group_obs)),
            ("ttc", time_to_collision(states[idx], coords[idx], sub_flags, group_obs, settings.ttc_offsets, footprint)),
        ):
            for i, r in zip(idx, results):
                per_metric[name][i] = r
    if "hc" in definition.names:
        per_metric["hc"] = [None] * num_p
        for group_hist, idx in _groups(hist_list):
            for i, r in zip(idx, history_comfort(states[idx], group_hist)):
                per_metric["hc"][i] = r
    if "c" in definition.names:
        per_metric["c"] = simulated_comfort(states)
    progress = raw_progress(coords, layers.centerline)
    names = [m for m in definition.names if m != "ec" and m != "ep"]
    return [ProposalScore({k: per_metric[k][p] for k in names}, float(progress[p])) for p in range(num_p)]


def epdms(values: dict[str, float]) -> float:
    """(product of multipliers) x (weighted mean of EP, TTC, LK, HC, EC); a NaN EC drops out with its weight."""
    return EPDMS.score(values)


def human_filter(
    agent: dict[str, float], human: dict[str, float], definition: MetricDefinition = EPDMS
) -> dict[str, float]:
    """f_m = 1 where the human's value is exactly 0, else the agent's (§3.2); a human 0.5 does not filter."""
    return {m: (1.0 if m in definition.filtered and human.get(m) == 0.0 else v) for m, v in agent.items()}


@dataclass(frozen=True)
class SceneScore:
    """A scene's score under ``definition`` and every sub-metric; ``values`` are the (filtered) numbers the score
    is computed from."""

    token: str
    metrics: dict[str, MetricResult]
    """The agent's own results, before the human filter (EP normalised, EC if a previous frame was given)."""
    values: dict[str, float]
    """After the human filter: what the score uses and what reports print."""
    score: float
    human: dict[str, MetricResult] | None = None
    reference_progress_m: float | None = None
    progress_normaliser_m: float | None = None
    filtered: tuple[str, ...] = ()
    """Metrics the human filter set to 1."""
    definition: MetricDefinition = EPDMS
    extras: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        # The printed sub-scores and the score always come from the same numbers (NAVSIM #158, #172).
        recomputed = self.definition.score(self.values)
        if not (np.isclose(recomputed, self.score) or (np.isnan(recomputed) and np.isnan(self.score))):
            raise AssertionError(f"{self.token}: score {self.score} disagrees with its sub-scores ({recomputed})")

    @property
    def metric_version(self) -> str:
        return self.definition.version

    @property
    def multiplier_product(self) -> float:
        return float(np.prod([self.values[m] for m in self.definition.multipliers]))


def assemble(
    token: str,
    agent: ProposalScore,
    reference: ProposalScore | None,
    ec: MetricResult,
    human: dict[str, MetricResult] | None,
    settings: MetricSettings = NOMINAL,
) -> SceneScore:
    """EPDMS: EP normalisation against the reference (before any filter), EC, the human filter, and the score."""
    pool = [(agent.progress_m, agent.multiplier_product)]
    if reference is not None:
        pool.append((reference.progress_m, reference.multiplier_product))
    metrics = dict(agent.metrics)
    metrics["ep"] = normalised_progress(agent.progress_m, pool, settings.ep_min_progress_m)
    metrics["ec"] = ec
    raw = {m: metrics[m].value for m in EPDMS.names}
    values = raw if human is None else human_filter(raw, {m: r.value for m, r in human.items()})
    changed = tuple(m for m in EPDMS.names if values[m] != raw[m] and not (np.isnan(values[m]) and np.isnan(raw[m])))
    return SceneScore(
        token,
        metrics,
        values,
        EPDMS.score(values),
        human,
        None if reference is None else reference.progress_m,
        max(p * m for p, m in pool),
        changed,
    )


def assemble_pdms(token: str, agent: ProposalScore, reference: ProposalScore | None) -> SceneScore:
    """PDMS (NAVSIM v1.1): EP masked by each proposal's own NC x DAC and normalised by the best masked progress of
    the agent and the reference; no filter, no EC."""
    pool = [(agent.progress_m, agent.product(PDMS))]
    if reference is not None:
        pool.append((reference.progress_m, reference.product(PDMS)))
    metrics = dict(agent.metrics)
    metrics["ep"] = masked_progress(agent.progress_m, pool[0][1], pool)
    values = {m: metrics[m].value for m in PDMS.names}
    return SceneScore(
        token,
        metrics,
        values,
        PDMS.score(values),
        None,
        None if reference is None else reference.progress_m,
        max(p * m for p, m in pool),
        (),
        definition=PDMS,
    )
