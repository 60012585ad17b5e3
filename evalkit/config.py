"""The run configuration: one typed, frozen record of everything a run does, checked once when it is made.

Every entry point builds a :class:`RunConfig` (the CLI from options generated from its fields, sweeps from YAML,
Python callers directly), and the checks live in ``__post_init__`` only, so a bad value is refused with the same
message wherever it comes from (and ``dataclasses.replace`` re-checks). Choices are enums whose values are the
strings the files and the command line use.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import typing
from dataclasses import MISSING, asdict, dataclass, field, fields

from evalkit.agents.registry import DEFAULT_AGENT
from evalkit.core import constants as C
from evalkit.core.checks import is_int, is_number
from evalkit.core.types import Choice, TrafficPolicy
from evalkit.metrics.definition import CLS, RUN_METRICS, definition
from evalkit.metrics.two_stage import KERNEL_SIGMA_SQUARED_M2

DEFAULT_SPLIT = "navhard-mini"


class EvalMode(Choice):
    NAVSIM = "navsim"
    """Stage 2 from the pre-computed follow-ups, weighted by the stage-1 endpoint (NAVSIM's protocol)."""
    EXACT = "exact"
    """Also stage 2 from where the agent's own stage-1 plan went."""
    CLOSED_LOOP = "closed-loop"
    """One closed-loop drive per stage-1 scene (``evalkit.sim.closed_loop``), scored with CLS."""


class RecordMode(Choice):
    ALL = "all"
    FAILURES = "failures"
    """Scenes with an invalid plan or a multiplier below 1."""


HUMAN_FILTER = {"auto": None, "on": True, "off": False}
"""How the command line and tables spell the human filter's three settings (auto: real frames only, as NAVSIM)."""


def human_filter_text(value: bool | None) -> str:
    return next(k for k, v in HUMAN_FILTER.items() if v is value)


@dataclass(frozen=True)
class DriveSettings:
    """How long a drive lasts and how often the agent re-plans."""

    horizon_s: float = 15.0
    replan_hz: float = 2.0
    traffic: TrafficPolicy = TrafficPolicy.REACTIVE

    def __post_init__(self):
        object.__setattr__(self, "traffic", TrafficPolicy.parse(self.traffic, "traffic"))
        steps = self.horizon_s / C.SIM_DT_S
        if not (
            isinstance(self.horizon_s, (int, float)) and self.horizon_s >= 4.0 and abs(steps - round(steps)) < 1e-9
        ):
            raise ValueError(f"horizon_s: expected a number of seconds >= 4 on the 0.1 s grid, got {self.horizon_s!r}")
        interval = 1.0 / self.replan_hz if isinstance(self.replan_hz, (int, float)) and self.replan_hz > 0 else math.nan
        if not (
            0.1 - 1e-9 <= interval <= 4.0 + 1e-9 and abs(interval / C.SIM_DT_S - round(interval / C.SIM_DT_S)) < 1e-6
        ):
            raise ValueError(
                f"replan_hz: expected a rate whose interval is a multiple of 0.1 s between 0.1 and 4 s "
                f"(0.25 ... 10 Hz), got {self.replan_hz!r}"
            )

    @property
    def num_steps(self) -> int:
        return int(round(self.horizon_s / C.SIM_DT_S))

    @property
    def replan_steps(self) -> int:
        return int(round(1.0 / (self.replan_hz * C.SIM_DT_S)))


def _help(text: str, **extra) -> dict:
    return {"help": text, **extra}


@dataclass(frozen=True)
class RunConfig:
    agent: str = field(default=DEFAULT_AGENT, metadata=_help("registry name (listed below) or package.module:Class"))
    agent_params: dict = field(default_factory=dict, metadata=_help("agent constructor parameters", cli=False))
    split: str = field(default=DEFAULT_SPLIT, metadata=_help("built-in split name (see `evalkit scenarios list`)"))
    stages: int = field(default=2, metadata=_help("1: stage 1 only; 2: both stages (two-stage splits)", choices=(1, 2)))
    metric: str = field(
        default="epdms",
        metadata=_help(
            "epdms: NAVSIM v2's extended score; pdms: NAVSIM v1.1's PDMS (no human filter, no EC; log replay unless --traffic says)",
            choices=RUN_METRICS,
        ),
    )
    traffic: TrafficPolicy | None = field(
        default=None,
        metadata=_help(
            "reactive: IDM vehicles react to the ego (navhard); log: every object replays its log "
            "(default: reactive for epdms, log for pdms, as NAVSIM v1 replayed logs)"
        ),
    )
    mode: EvalMode = field(
        default=EvalMode.NAVSIM,
        metadata=_help(
            "exact: also score stage 2 from where the plan really went; closed-loop: drive each stage-1 scene closed-loop, "
            "re-planning every 1/--replan-hz s for --horizon-s s, scored with CLS"
        ),
    )
    horizon_s: float = field(
        default=15.0, metadata=_help("closed-loop: length of each drive [s] (>= 4, on the 0.1 s grid)")
    )
    replan_hz: float = field(
        default=2.0,
        metadata=_help(
            "closed-loop: re-planning rate [Hz] (interval a multiple of 0.1 s, 0.1 ... 4 s; 0.25 executes each plan for 4 s)"
        ),
    )
    human_filter: bool | None = field(default=None, metadata=_help("auto: on real frames only, as NAVSIM"))
    workers: int = field(default=1, metadata=_help("worker processes (or Ray actors)", minimum=1))
    limit: int | None = field(default=None, metadata=_help("only the first N groups", minimum=1))
    agent_timeout_s: float | None = field(
        default=30.0,
        metadata=_help(
            "hard limit per planner call [s]: an overrun kills the planner's process, marks the scene invalid "
            "and restarts it; None: no limit"
        ),
    )
    agent_init_timeout_s: float | None = field(
        default=600.0,
        metadata=_help(
            "hard limit on building and initialize() of the agent [s], at the start and at every restart; None: no limit"
        ),
    )
    planner_budget_ms: float | None = field(
        default=None, metadata=_help("mark calls slower than this [ms] in the results")
    )
    record: RecordMode | None = field(
        default=None,
        metadata=_help(
            "write a rerun recording (.rrd) per scene into OUT/recordings/ and a PNG of each multiplier failure into OUT/snapshots/"
        ),
    )
    kernel_sigma_squared_m2: float = field(
        default=KERNEL_SIGMA_SQUARED_M2,
        metadata=_help("variance of the stage-2 weighting kernel [m^2] (NAVSIM: 0.1; others are a sensitivity study)"),
    )
    seed: int = field(
        default=0, metadata=_help("seeds Python's, numpy's and torch's global RNGs per group (stochastic planners)")
    )
    frame_cache: str | None = field(
        default=None,
        metadata=_help("directory of rendered camera frames shared between runs (never changes a score)", cli=False),
    )

    def __post_init__(self):
        if self.metric not in RUN_METRICS:
            raise ValueError(f"metric: expected one of {', '.join(RUN_METRICS)}, got {self.metric!r}")
        if self.traffic is None:
            object.__setattr__(self, "traffic", TrafficPolicy.REACTIVE if self.metric == "epdms" else TrafficPolicy.LOG)
        for name, cls in (("traffic", TrafficPolicy), ("mode", EvalMode)):
            object.__setattr__(self, name, cls.parse(getattr(self, name), name))
        if self.mode is EvalMode.CLOSED_LOOP:
            if self.metric != "epdms":
                raise ValueError(
                    f"metric: a closed-loop run scores its windows with EPDMS; expected epdms, got {self.metric!r}"
                )
            self.drive_settings()  # ValueError naming horizon_s or replan_hz
        if self.record is not None:
            object.__setattr__(self, "record", RecordMode.parse(self.record, "record"))
        if not isinstance(self.agent, str) or not self.agent:
            raise ValueError(f"agent: expected a registry name or package.module:Class, got {self.agent!r}")
        if not isinstance(self.agent_params, dict):
            raise ValueError(f"agent_params: expected a mapping of constructor parameters, got {self.agent_params!r}")
        if not isinstance(self.split, str) or not self.split:
            raise ValueError(f"split: expected a split name, got {self.split!r}")
        if not is_int(self.stages) or self.stages not in (1, 2):
            raise ValueError(f"stages: expected 1 or 2, got {self.stages!r}")
        if self.human_filter not in (None, True, False) or not isinstance(self.human_filter, (bool, type(None))):
            raise ValueError(f"human_filter: expected None (auto), True (on) or False (off), got {self.human_filter!r}")
        if self.human_filter and not definition(self.metric).filtered:
            raise ValueError(f"human_filter: {self.metric} has no human filter (NAVSIM v1.1); expected auto or off")
        for name in ("workers", "limit"):
            value = getattr(self, name)
            if not (value is None and name == "limit") and not (is_int(value) and value >= 1):
                raise ValueError(f"{name}: expected an integer >= 1, got {value!r}")
        if not is_int(self.seed):
            raise ValueError(f"seed: expected an integer, got {self.seed!r}")
        for name, optional, what in (
            ("agent_timeout_s", True, "number of seconds"),
            ("agent_init_timeout_s", True, "number of seconds"),
            ("planner_budget_ms", True, "number of ms"),
            ("kernel_sigma_squared_m2", False, "variance in m^2"),
        ):
            value = getattr(self, name)
            if not (value is None and optional) and not (is_number(value) and value > 0):
                raise ValueError(f"{name}: expected a positive {what}, got {value!r}")

    def drive_settings(self) -> DriveSettings:
        """Closed loop: the drive's :class:`DriveSettings`."""
        return DriveSettings(self.horizon_s, self.replan_hz, self.traffic)

    @property
    def score_definition(self):
        """What the run's headline score is: CLS for a closed-loop run, else the ``metric``'s definition."""
        return CLS if self.mode is EvalMode.CLOSED_LOOP else definition(self.metric)

    def config_hash(self) -> str:
        """Everything that can change a score (not the workers, recordings or frame cache, which must not)."""
        doc = {k: v for k, v in asdict(self).items() if k not in EXECUTION_ONLY}
        doc.update(HASH_PINNED)
        for key, default in HASH_OMITTED_AT_DEFAULT.items():
            if doc[key] == default:
                del doc[key]
        doc["metric_version"] = definition(self.metric).version
        if self.mode is EvalMode.CLOSED_LOOP:
            doc["closed_loop_version"] = CLS.version
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:12]

    def to_json(self) -> dict:
        """Plain data (enums as their values), as ``run.json`` and ``summary.json`` hold it."""
        return json.loads(json.dumps(asdict(self), default=str))


EXECUTION_ONLY = ("workers", "record", "frame_cache", "planner_budget_ms", "agent_init_timeout_s")
"""RunConfig fields that change how a run executes or is reported, never its scores (left out of the config hash,
so a resume may change them: the budget flags are derived from the stored latencies when the results are
written)."""
HASH_PINNED = {"planner_budget_ms": None}
"""Execution-only fields that were hashed once, hashed at their old default ever since: every earlier run's hash
still matches (resume, sweeps' finished cells, comparisons)."""
HASH_OMITTED_AT_DEFAULT = {"metric": "epdms", "horizon_s": 15.0, "replan_hz": 2.0}
"""Fields added after runs were hashed, left out of the hash at their default (the metric's version is hashed),
so the same earlier hashes stay valid."""


# --- the command line ---------------------------------------------------------------------------------------------
def _option_type(hint):
    """(argparse type, choices) of a field's type hint."""
    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    base = args[0]
    if isinstance(base, type) and issubclass(base, Choice):
        return str, [m.value for m in base]
    return base, None


def add_run_options(parser: argparse.ArgumentParser, only: tuple[str, ...] | None = None, **choices) -> None:
    """``--FIELD`` options for the RunConfig fields (all that have a command-line form, or ``only``), with types,
    choices, defaults and help taken from the fields; ``choices`` narrows a field's choices (``mode=("navsim",)``)."""
    hints = typing.get_type_hints(RunConfig)
    for f in fields(RunConfig):
        if not f.metadata.get("cli", True) or (only is not None and f.name not in only):
            continue
        default = f.default if f.default is not MISSING else f.default_factory()
        flag = "--" + f.name.replace("_", "-")
        help_text = f.metadata.get("help", "")
        if f.name == "human_filter":
            parser.add_argument(
                flag,
                choices=tuple(HUMAN_FILTER),
                default=human_filter_text(default),
                help=f"{help_text} (default: %(default)s)",
            )
            continue
        kind, allowed = _option_type(hints[f.name])
        allowed = choices.get(f.name, f.metadata.get("choices", allowed))
        shown = str(default) if default is not None else None
        parser.add_argument(
            flag,
            type=kind,
            choices=allowed,
            default=shown if allowed and kind is str else default,
            help=help_text + (" (default: %(default)s)" if default is not None else ""),
        )


def config_from_args(args: argparse.Namespace, **values) -> RunConfig:
    """The RunConfig of parsed options (``add_run_options``), with ``values`` set on top (e.g. ``agent_params``)."""
    given = {f.name: getattr(args, f.name) for f in fields(RunConfig) if hasattr(args, f.name)}
    if "human_filter" in given:
        given["human_filter"] = HUMAN_FILTER[given["human_filter"]]
    return RunConfig(**{**given, **values})
