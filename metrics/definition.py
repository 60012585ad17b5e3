"""The metric definitions a result can name: EPDMS (NAVSIM v2, the default) and PDMS (NAVSIM v1.1), each with its
version, sub-metrics and their roles (``docs/spec.md``; PDMS from NAVSIM v1.1's ``docs/metrics.md`` and
``pdm_scorer.py``).

Light on purpose (no numpy): the command line, run configurations and result readers need these names without
importing the scorer.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class MetricDefinition:
    """How a scene's score is made from its sub-metrics: (product of ``multipliers``) x (weighted mean of
    ``weights``); a sub-metric with weight 0 is computed and reported but moves no score (PDMS's DDC)."""

    name: str
    """The score's key in every result file (``epdms``, ``pdms``) and the ``--metric`` value."""
    label: str
    version: str
    """Bump with every change that can move a score; every result carries it."""
    multipliers: tuple[str, ...]
    weights: Mapping[str, float]
    filtered: tuple[str, ...]
    """The human filter's columns (empty: the definition has no filter)."""
    optional: tuple[str, ...] = ()
    """Weighted sub-metrics that drop out with their weight when NaN (EPDMS's EC without a previous frame)."""

    @property
    def names(self) -> tuple[str, ...]:
        """Every sub-metric, in the order tables print them."""
        return self.multipliers + tuple(self.weights)

    def score(self, values: Mapping[str, float]) -> float:
        product = math.prod(values[m] for m in self.multipliers)
        terms = [
            (w, values[m])
            for m, w in self.weights.items()
            if w > 0 and not (m in self.optional and math.isnan(values[m]))
        ]
        return product * sum(w * v for w, v in terms) / sum(w for w, _ in terms)


EPDMS = MetricDefinition(
    "epdms",
    "EPDMS",
    "epdms-navsim-v2.2-r2",
    ("nc", "dac", "ddc", "tlc"),
    {"ep": 5.0, "ttc": 5.0, "lk": 2.0, "hc": 2.0, "ec": 2.0},
    ("nc", "dac", "ddc", "tlc", "ep", "ttc", "lk", "hc"),
    optional=("ec",),
)
"""NAVSIM v2's extended score (spec §3); EC is never filtered (§3.2)."""
PDMS = MetricDefinition(
    "pdms", "PDMS", "pdms-navsim-v1.1-r1", ("nc", "dac"), {"ep": 5.0, "ttc": 5.0, "c": 2.0, "ddc": 0.0}, ()
)
"""NAVSIM v1.1's score: NC x DAC x (5 EP + 5 TTC + 2 C) / 12. DDC is reported with weight 0 (v1.1 zeroed it after
navsim #14); C is nuPlan's comfort on the 41 simulated states alone (no history); EP is masked by the agent's own
multipliers (v1.1's quirk, navsim #56); no human filter and no EC."""
CLS = MetricDefinition(
    "cls", "CLS", "cls-evalkit-r4", ("nc", "dac", "ddc", "tlc", "mp"), {"ep": 5.0, "ttc": 5.0, "lk": 2.0, "hc": 2.0}, ()
)
"""evalkit's closed-loop score of one whole drive (``evalkit run --mode closed-loop``, :mod:`evalkit.metrics.closed_loop`):
EPDMS's multipliers over the whole drive and nuPlan's "ego is making progress" (MP: EP of at least 0.2), EP against
PDM-Closed driven closed-loop, TTC / LK / HC averaged over the drive's 4 s windows; no EC (a drive has one rollout,
not two frames' plans) and no filter of its own (its first window keeps the stage-1 human filter). r1 had no MP, so
a planner that stood still kept 9 of 14 weight points; r2's drives met pure IDM traffic and ended where the generated
road network does (r3: the traffic follows its log until the ego presses it, the roads leaving the network go on,
and each window is filtered by the logged expert's own drive; issue 34). r4: EP's normaliser, PDM-Closed driven
closed-loop, plans with its chosen IDM proposal as NAVSIM's PDM-Closed does, no longer with that proposal's tracked
states (tracked again by the drive, they overshot its stops)."""
DEFINITIONS = {d.name: d for d in (EPDMS, PDMS, CLS)}
RUN_METRICS = ("epdms", "pdms")
"""The ``--metric`` choices: what each scored scene (and each closed-loop window) is scored with."""
ALL_NAMES = tuple(dict.fromkeys(n for d in DEFINITIONS.values() for n in d.names))
"""Every sub-metric any definition has (what a results reader looks for)."""
SCORE_KEYS = tuple(DEFINITIONS)


def definition(name: str | None) -> MetricDefinition:
    """The definition called ``name`` (None: EPDMS, what results written before PDMS existed hold)."""
    if name is None:
        return EPDMS
    if name not in DEFINITIONS:
        raise ValueError(f"metric: expected one of {', '.join(DEFINITIONS)}, got {name!r}")
    return DEFINITIONS[name]


METRIC_VERSION = EPDMS.version
MULTIPLIERS = EPDMS.multipliers
WEIGHTS = dict(EPDMS.weights)
METRIC_NAMES = EPDMS.names
FILTERED = EPDMS.filtered
