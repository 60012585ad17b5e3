"""The two JSON files of a run directory as typed records: :class:`RunMeta` (``run.json``, written when a run
starts) and :class:`RunSummary` (``summary.json``, written last, so its presence means the run is complete).

Each has one writer (``to_json``) and one reader (``from_json``, which names the file and the field when one is
missing or of the wrong type); every command reads them through :class:`~evalkit.results.rundir.RunDir`. The
on-disk layout is the one runs have always written, so older runs and shipped archives load: fields added later
(``metric``, ``split_version``) read as their historical defaults when absent.

:func:`comparability` is the one rule saying whether two finished runs may be ranked or compared.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from evalkit.config import RunConfig

LEGACY_METRIC = "epdms"
"""The headline metric of summaries written before runs recorded one (EPDMS was the only one)."""
MUST_MATCH = ("metric_version", "split", "stages")
"""Summary fields that make two runs incomparable when they differ (a ranking or comparison may override it)."""
NOTED = ("traffic", "mode", "human_filter", "limit")
"""Configuration fields that may differ on purpose (an ablation of the environment) but are worth saying."""


class RunFileError(ValueError):
    """A run file that is not what it should be; the message names the file, the field and what was expected."""


def _field(doc: dict, key: str, kinds: tuple[type, ...], source: str, what: str, default: Any = ...) -> Any:
    if key not in doc:
        if default is not ...:
            return default
        raise RunFileError(f"{source}: no field {key!r} (expected {what})")
    value = doc[key]
    if not isinstance(value, kinds) or isinstance(value, bool) and bool not in kinds:
        raise RunFileError(f"{source}: field {key!r} is {value!r}; expected {what}")
    return value


@dataclass(frozen=True)
class RunMeta:
    """``run.json``: what a run was started with, written before its first group."""

    config: dict
    """The :class:`~evalkit.config.RunConfig` as plain data (``RunConfig.to_json``)."""
    config_hash: str
    metric_version: str
    """The version of the run's headline score (CLS for a closed-loop run, else its metric's)."""
    split_version: str | None = None
    """None for a run from before runs recorded it (such a run is never resumed or reused)."""
    reweighted_from: str | None = None
    """The finished run whose follow-ups this one re-weighted (``evalkit sweep``'s kernel axis), if any."""
    traffic_rules_version: str | None = None
    """The rules the recorded traffic followed (:func:`evalkit.scenarios.splits.traffic_rules_version`) on an
    imported split of recorded logs; None on a built-in split."""

    @classmethod
    def of(cls, cfg: RunConfig, reweighted_from: str | None = None) -> RunMeta:
        from evalkit.scenarios.splits import split_version, traffic_rules_version

        return cls(
            cfg.to_json(),
            cfg.config_hash(),
            cfg.score_definition.version,
            split_version(cfg.split),
            reweighted_from,
            traffic_rules_version(cfg.split),
        )

    def run_config(self) -> RunConfig:
        return RunConfig(**self.config)

    def to_json(self) -> dict:
        doc = {
            "config": self.config,
            "config_hash": self.config_hash,
            "metric_version": self.metric_version,
            "split_version": self.split_version,
        }
        if self.reweighted_from is not None:
            doc["reweighted_from"] = self.reweighted_from
        if self.traffic_rules_version is not None:
            doc["traffic_rules_version"] = self.traffic_rules_version
        return doc

    @classmethod
    def from_json(cls, doc: Any, source: str = "run.json") -> RunMeta:
        if not isinstance(doc, dict):
            raise RunFileError(f"{source}: expected a JSON object, got {type(doc).__name__}")
        return cls(
            _field(doc, "config", (dict,), source, "the run's configuration, an object"),
            _field(doc, "config_hash", (str,), source, "the configuration hash, a string"),
            _field(doc, "metric_version", (str,), source, "the metric version, a string"),
            _field(doc, "split_version", (str, type(None)), source, "the split version, a string", None),
            _field(doc, "reweighted_from", (str, type(None)), source, "a run directory, a string", None),
            _field(
                doc, "traffic_rules_version", (str, type(None)), source, "the traffic rules' version, a string", None
            ),
        )


@dataclass(frozen=True)
class RunSummary:
    """``summary.json``: a finished run's headline score, stage means, counts and provenance."""

    agent: str
    split: str
    stages: int
    traffic: str
    metric: str
    """The headline score's name: ``epdms``, ``pdms`` or (closed loop) ``cls``; the file holds the score under it."""
    score: float
    score_exact: float | None
    """The score with exact stage 2 (``--mode exact``), else None."""
    stage_one: dict
    """Mean of each sub-metric and the score over stage 1 (two-stage runs) or every frame (one-stage)."""
    stage_two: dict | None
    groups: int
    scenes: int
    valid_scenes: int
    invalid_scenes: int
    invalid_reasons: tuple[str, ...]
    metric_version: str
    split_version: str | None
    config: dict
    config_hash: str
    environment: dict
    """Code commit and package versions (:func:`evalkit.results.provenance.environment`)."""
    wall_time_s: float
    planner_latency_ms: dict
    """p50, p95 and max of the planner's calls [ms]; empty when no call was timed."""
    over_budget_calls: int
    extra: dict = field(default_factory=dict)
    """What some runs add: a submission's token matching, a closed-loop run's ``epdms_windowed`` and
    ``closed_loop`` settings."""

    @property
    def definition(self):
        """The headline metric's :class:`~evalkit.metrics.definition.MetricDefinition`."""
        from evalkit.metrics.definition import definition

        return definition(self.metric)

    def run_config(self) -> RunConfig:
        return RunConfig(**self.config)

    def to_json(self) -> dict:
        return {
            "agent": self.agent,
            "split": self.split,
            "stages": self.stages,
            "traffic": self.traffic,
            "metric": self.metric,
            self.metric: self.score,
            f"{self.metric}_exact": self.score_exact,
            "stage_one": self.stage_one,
            "stage_two": self.stage_two,
            "groups": self.groups,
            "scenes": self.scenes,
            "valid_scenes": self.valid_scenes,
            "invalid_scenes": self.invalid_scenes,
            "invalid_reasons": list(self.invalid_reasons),
            "metric_version": self.metric_version,
            "split_version": self.split_version,
            "config": self.config,
            "config_hash": self.config_hash,
            "environment": self.environment,
            "wall_time_s": self.wall_time_s,
            "planner_latency_ms": self.planner_latency_ms,
            "over_budget_calls": self.over_budget_calls,
            **self.extra,
        }

    @classmethod
    def from_json(cls, doc: Any, source: str = "summary.json") -> RunSummary:
        if not isinstance(doc, dict):
            raise RunFileError(f"{source}: expected a JSON object, got {type(doc).__name__}")
        metric = _field(doc, "metric", (str,), source, "the headline metric's name", LEGACY_METRIC)
        number = (int, float)
        # the file's keys: the fields by name, but the headline score stored under its metric's name
        known = {f.name for f in fields(cls)} - {"score", "score_exact", "extra"} | {metric, f"{metric}_exact"}
        return cls(
            agent=_field(doc, "agent", (str,), source, "the agent's name"),
            split=_field(doc, "split", (str,), source, "the split's name"),
            stages=_field(doc, "stages", (int,), source, "1 or 2"),
            traffic=_field(doc, "traffic", (str,), source, "the traffic policy"),
            metric=metric,
            score=float(_field(doc, metric, number, source, f"the run's {metric}, a number")),
            score_exact=_field(doc, f"{metric}_exact", (*number, type(None)), source, "a number or null", None),
            stage_one=_field(doc, "stage_one", (dict,), source, "the stage-1 means, an object"),
            stage_two=_field(
                doc, "stage_two", (dict, type(None)), source, "the stage-2 means, an object or null", None
            ),
            groups=_field(doc, "groups", (int,), source, "a count"),
            scenes=_field(doc, "scenes", (int,), source, "a count"),
            valid_scenes=_field(doc, "valid_scenes", (int,), source, "a count"),
            invalid_scenes=_field(doc, "invalid_scenes", (int,), source, "a count"),
            invalid_reasons=tuple(_field(doc, "invalid_reasons", (list,), source, "a list of reasons", [])),
            metric_version=_field(doc, "metric_version", (str,), source, "the metric version"),
            split_version=_field(doc, "split_version", (str, type(None)), source, "the split version", None),
            config=_field(doc, "config", (dict,), source, "the run's configuration, an object"),
            config_hash=_field(doc, "config_hash", (str,), source, "the configuration hash"),
            environment=_field(doc, "environment", (dict,), source, "the provenance, an object", {}),
            wall_time_s=float(_field(doc, "wall_time_s", number, source, "seconds", float("nan"))),
            planner_latency_ms=_field(doc, "planner_latency_ms", (dict,), source, "latency percentiles", {}),
            over_budget_calls=_field(doc, "over_budget_calls", (int,), source, "a count", 0),
            extra={k: v for k, v in doc.items() if k not in known},
        )


@dataclass(frozen=True)
class Mismatch:
    """Why two runs are not on the same footing: ``hard`` ones make them incomparable unless overridden."""

    hard: tuple[str, ...]
    noted: tuple[str, ...]


def comparability(base: RunSummary, new: RunSummary, base_name: str = "BASE", new_name: str = "NEW") -> Mismatch:
    """The one rule for whether two finished runs may be ranked or compared: the same split (name and, where both
    recorded it, version), number of stages and metric version, else a hard mismatch naming the field; the
    environment settings that may differ on purpose (traffic, mode, human filter, limit) are noted. (A different
    headline metric is no mismatch to override: the caller refuses it outright.)"""
    hard = []
    if base.split == new.split and base.split_version and new.split_version and base.split_version != new.split_version:
        hard.append(
            f"split_version differs: {base_name} was scored on {base.split_version}, {new_name} on {new.split_version}"
        )
    for key in MUST_MATCH:
        b, n = getattr(base, key), getattr(new, key)
        if b != n:
            hard.append(f"{key} differs: {base_name} has {b!r}, {new_name} has {n!r}")
    noted = [
        f"{key} differs: {base.config.get(key)!r} in {base_name}, {new.config.get(key)!r} in {new_name}"
        for key in NOTED
        if base.config.get(key) != new.config.get(key)
    ]
    return Mismatch(tuple(hard), tuple(noted))
