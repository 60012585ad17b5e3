"""``evalkit run``: drive an agent through the PseudoSim environment over a split and write the results.

Each group's scene records are written to ``DIR/groups/GROUP.json`` (atomically) as soon as the group is done, so an
interrupted run resumes with ``--resume`` without redoing or losing finished groups. Groups are spread over worker
processes that each build the agent once; the driver alone writes files, in group order, so the same inputs give
identical results whatever the number of workers.
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from agents.registry import DEFAULT_AGENT, resolve_agent
from evalkit import provenance
from evalkit.backends import BACKENDS, map_groups
from evalkit.env import PseudoSimEnv
from evalkit.core.files import atomic_write
from evalkit.records import GroupResult
from evalkit.results import leaderboard_markdown, navsim_csv, scene_rows, stage_means, write_parquet
from evalkit.rundir import RunDir, RunDirError, write_json
from metrics.epdms import METRIC_VERSION
from metrics.two_stage import KERNEL_SIGMA_SQUARED_M2


@dataclass(frozen=True)
class RunConfig:
    agent: str = DEFAULT_AGENT
    agent_params: dict = field(default_factory=dict)
    split: str = "navhard-mini"
    stages: int = 2
    traffic: str = "reactive"
    mode: str = "navsim"
    """"navsim" (pre-computed follow-ups, kernel weights) or "exact" (stage 2 also from where the plan really went)."""
    human_filter: bool | None = None
    workers: int = 1
    limit: int | None = None
    agent_timeout_s: float = 30.0
    planner_budget_ms: float | None = None
    record: str | None = None
    """rerun recordings: "all" scenes, "failures" (invalid plan or a multiplier below 1), or None."""
    kernel_sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2
    """Variance [m^2] of the stage-2 weighting kernel (NAVSIM's 0.1; other values are a sensitivity study)."""
    seed: int = 0
    """Seeds Python's, numpy's and torch's global generators before every group (mixed with the group's token), so a
    stochastic planner gives the same plans whatever the number of workers or the order groups run in."""
    frame_cache: str | None = None
    """Directory of rendered camera frames shared between runs (a sweep's cells); never changes a score."""

    def config_hash(self) -> str:
        """Everything that can change a score (not the workers, recordings or frame cache, which must not)."""
        doc = {k: v for k, v in asdict(self).items() if k not in EXECUTION_ONLY}
        doc["metric_version"] = METRIC_VERSION
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:12]

    def validate(self) -> "RunConfig":
        """Raises ValueError naming the field and what it expects; returns self."""
        choices = {"stages": (1, 2), "traffic": ("reactive", "log"), "mode": ("navsim", "exact"),
                   "human_filter": (None, True, False), "record": (None, "all", "failures")}
        for name, allowed in choices.items():
            value = getattr(self, name)
            if not any(value is a or (type(value) is type(a) and value == a) for a in allowed):
                raise ValueError(f"{name}: expected one of {', '.join(map(repr, allowed))}, got {value!r}")
        if not isinstance(self.agent, str) or not self.agent:
            raise ValueError(f"agent: expected a registry name or package.module:Class, got {self.agent!r}")
        if not isinstance(self.agent_params, dict):
            raise ValueError(f"agent_params: expected a mapping of constructor parameters, got {self.agent_params!r}")
        if not isinstance(self.split, str):
            raise ValueError(f"split: expected a split name, got {self.split!r}")
        for name, low in (("workers", 1), ("limit", 1)):
            value = getattr(self, name)
            if not (value is None and name == "limit") and not (isinstance(value, int) and not isinstance(value, bool) and value >= low):
                raise ValueError(f"{name}: expected an integer >= {low}, got {value!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool):
            raise ValueError(f"seed: expected an integer, got {self.seed!r}")
        sigma = self.kernel_sigma_squared_m2
        if isinstance(sigma, bool) or not isinstance(sigma, (int, float)) or not sigma > 0:
            raise ValueError(f"kernel_sigma_squared_m2: expected a positive variance in m^2, got {sigma!r}")
        return self


EXECUTION_ONLY = ("workers", "record", "frame_cache")
"""RunConfig fields that change how a run executes, never its scores (left out of the config hash)."""


def run(cfg: RunConfig, out: Path, resume: bool = False, progress=None, backend: str = "local",
        address: str | None = None) -> dict:
    """Run ``cfg`` into ``out``; returns the summary. ``progress(done, total)`` is called after every group.

    ``backend`` "local" (worker processes on this machine) or "ray" (actors on the Ray cluster at ``address``, or a
    local one); either way the driver alone writes the files, so both give the same bytes. Finished groups are only
    on disk while the run goes on (the driver's memory does not grow with the run), and read back at the end."""
    from scenarios.splits import ensure_split

    cfg.validate()
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    out = Path(out)
    run_dir = RunDir(out)
    meta_path = out / "run.json"
    if meta_path.exists():
        previous = run_dir.meta()
        if not resume:
            raise RunDirError(f"{out} already holds a run (config {previous['config_hash']}); pass --resume to continue it or choose another --out")
        if previous["config_hash"] != cfg.config_hash():
            raise RunDirError(f"{out} holds a run with another configuration ({previous['config_hash']} != {cfg.config_hash()}); cannot resume it")
    split_dir = ensure_split(cfg.split)
    write_json(meta_path, {"config": asdict(cfg), "config_hash": cfg.config_hash(), "metric_version": METRIC_VERSION})
    probe = PseudoSimEnv(cfg.split, cfg.stages, cfg.traffic, cfg.human_filter, split_dir=str(split_dir))
    ids = probe.group_ids()[: cfg.limit] if cfg.limit else probe.group_ids()
    done = {gid for gid in ids if run_dir.has_group(gid)}
    pending = [g for g in ids if g not in done]
    start = time.perf_counter()
    if progress:
        progress(len(done), len(ids))
    for group in map_groups(cfg, str(split_dir), str(out), pending, backend, address):
        run_dir.write_group(group)
        done.add(group.id)
        if progress:
            progress(len(done), len(ids))
    groups = run_dir.groups(ids)
    return write_results(cfg, out, groups, time.perf_counter() - start, resolve_agent(cfg.agent, cfg.agent_params).name())


def reweighting_source(cfg: RunConfig, other: RunConfig) -> bool:
    """Whether a finished run of ``other`` holds everything a run of ``cfg`` would compute: the same configuration
    but the stage-2 kernel's variance, in NAVSIM mode on two stages. The kernel only weighs the pre-computed
    follow-ups by the stage-1 endpoint; no plan, rollout or scene score depends on it."""
    strip = lambda c: {k: v for k, v in asdict(c).items() if k not in EXECUTION_ONLY + ("kernel_sigma_squared_m2",)}
    return cfg.mode == "navsim" and cfg.stages == 2 and strip(cfg) == strip(other)


def reweight_run(cfg: RunConfig, source: Path, out: Path) -> dict:
    """A run of ``cfg`` made from the finished run in ``source`` (see :func:`reweighting_source`) by re-weighting
    its follow-ups with ``cfg.kernel_sigma_squared_m2``: the files a full run would write, timings copied."""
    from evalkit.protocol import load_groups, reweighted
    from scenarios.splits import ensure_split

    cfg.validate()
    source_summary, source_groups = RunDir(source).summary(), RunDir(source).groups()
    other = RunConfig(**source_summary["config"])
    if not reweighting_source(cfg, other):
        raise RunDirError(f"{source}: its configuration differs from this run's in more than the kernel variance")
    start = time.perf_counter()
    out = Path(out)
    protocol_groups = {g.id: g for g in load_groups(ensure_split(cfg.split), cfg.stages)}
    write_json(out / "run.json", {"config": asdict(cfg), "config_hash": cfg.config_hash(), "metric_version": METRIC_VERSION,
                                  "reweighted_from": str(source)})
    groups = []
    by_id = {g.id: g for g in source_groups}
    for g in [by_id[gid] for gid in protocol_groups if gid in by_id]:  # the run's order: the split's manifest order
        group = reweighted(g, protocol_groups[g.id], cfg.kernel_sigma_squared_m2)
        RunDir(out).write_group(group)
        groups.append(group)
    return write_results(cfg, out, groups, time.perf_counter() - start, source_summary["agent"])


def write_results(cfg: RunConfig, out: Path, groups: list[GroupResult], wall_s: float, agent_name: str) -> dict:
    rows = scene_rows(groups)
    write_parquet(out / "scores.parquet", rows)
    atomic_write(out / "scores.csv", navsim_csv(groups).encode())
    means = stage_means(groups)
    latency = np.array([r["latency_ms"] for r in rows])
    valid = [r["valid"] for r in rows]
    summary = {
        "agent": agent_name, "split": cfg.split, "stages": cfg.stages, "traffic": cfg.traffic,
        "epdms": means["score"], "epdms_exact": means.get("score_exact"), "stage_one": means["stage_one"], "stage_two": means.get("stage_two"),
        "groups": len(groups), "scenes": len(rows), "valid_scenes": int(sum(valid)), "invalid_scenes": int(len(valid) - sum(valid)),
        "invalid_reasons": sorted({r["reason"] for r in rows if not r["valid"]}),
        "metric_version": METRIC_VERSION, "config": asdict(cfg), "config_hash": cfg.config_hash(),
        "environment": provenance.environment(), "wall_time_s": wall_s,
        "planner_latency_ms": {"p50": float(np.percentile(latency, 50)), "p95": float(np.percentile(latency, 95)),
                               "max": float(latency.max())} if len(latency) else {},
        "over_budget_calls": int(sum(r["over_budget"] for r in rows)),
    }
    write_json(out / "summary.json", summary)
    from agents.submission import write_submission

    plans = {r.token: r.plan for g in groups for r in g.records if r.plan is not None}
    write_submission(out / "trajectories.json", plans, cfg.agent, cfg.split)
    table = leaderboard_markdown([(agent_name, means)], groups[0].two_stage if groups else False)
    if means.get("score_exact") is not None:
        table += f"\nExact stage 2 (from where the agent's own plan went): EPDMS {100 * means['score_exact']:.1f}\n"
    atomic_write(out / "leaderboard.md", table.encode())
    return summary
