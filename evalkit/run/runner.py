"""``evalkit run``: drive an agent through the PseudoSim environment over a split and write the results.

Each group's scene records are written to ``DIR/groups/GROUP.json`` (atomically) as soon as the group is done, so an
interrupted run resumes with ``--resume`` without redoing or losing finished groups. Groups are spread over worker
processes that each build the agent once; the driver alone writes files, in group order, so the same inputs give
identical results whatever the number of workers.
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from evalkit.config import EXECUTION_ONLY, EvalMode, RunConfig
from evalkit.core.files import atomic_write
from evalkit.metrics.definition import definition
from evalkit.results import provenance
from evalkit.results.records import GroupResult
from evalkit.results.rundir import RunDir, RunDirError
from evalkit.results.runfiles import RunMeta, RunSummary
from evalkit.results.tables import (
    budget_flagged,
    leaderboard_markdown,
    navsim_csv,
    scene_rows,
    stage_means,
    write_parquet,
)
from evalkit.run.backends import BACKENDS, map_groups
from evalkit.run.worker import planner_process
from evalkit.scenarios.imported import split_notes
from evalkit.scenarios.splits import ensure_split, scored_on, split_version, traffic_rules_version
from evalkit.sim.make import make_env

FAIL_FAST_GROUPS = 3
"""A run stops when its first this-many groups are all invalid for one reason (the agent cannot work at all)."""


class AllInvalid(RuntimeError):
    """The first groups of a run were all invalid for one reason; the message says which."""


def _one_failure(groups: list[GroupResult]) -> str | None:
    """The reason shared by every scene of ``groups`` when all are invalid for that one reason, else None."""
    reasons = {r.reason for g in groups for r in g.records}
    if len(groups) < FAIL_FAST_GROUPS or len(reasons) != 1 or any(r.valid for g in groups for r in g.records):
        return None
    return reasons.pop()


def _discard_fresh(out: Path, existed: bool) -> None:
    """Remove what a run that failed before finishing its first group left, so the same command can run again."""
    import shutil

    if not existed and out.is_dir():
        shutil.rmtree(out)


def run(
    cfg: RunConfig,
    out: Path,
    resume: bool = False,
    progress=None,
    backend: str = "local",
    address: str | None = None,
    summary_extra: dict | None = None,
    status=None,
    prepare_split=None,
) -> RunSummary:
    """Run ``cfg`` into ``out``; returns the summary. ``progress(done, total)`` is called after every group.

    ``backend`` "local" (worker processes on this machine) or "ray" (actors on the Ray cluster at ``address``, or a
    local one); either way the driver alone writes the files, so both give the same bytes. Finished groups are only
    on disk while the run goes on (the driver's memory does not grow with the run), and read back at the end.

    The agent is built once here first, so a bad name, parameter or missing checkpoint fails before anything is
    written; a new run whose first :data:`FAIL_FAST_GROUPS` groups all fail for one reason raises
    :class:`AllInvalid` with it and leaves no directory behind. ``summary_extra``: more entries for
    ``summary.json`` (``evalkit score`` records how the submission's tokens matched). ``status(message)`` is told
    each step before it starts (starting the agent, the split); ``prepare_split(name)`` returns the split's directory,
    generating it if needed (default :func:`~evalkit.scenarios.splits.ensure_split`; the CLI's shows progress)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    out = Path(out)
    run_dir = RunDir(out)
    meta_path = out / "run.json"
    if meta_path.exists():
        previous = run_dir.meta()
        if not resume:
            raise RunDirError(
                f"{out} already holds a run (config {previous.config_hash}); pass --resume to continue it or choose another --out"
            )
        if previous.config_hash != cfg.config_hash():
            raise RunDirError(
                f"{out} holds a run with another configuration ({previous.config_hash} != {cfg.config_hash()}); cannot resume it"
            )
        old = run_dir.stale_split(cfg.split)
        if old is not None:
            raise RunDirError(
                f"{out} was scored on {old}, but {cfg.split} is now {scored_on(cfg.split)} "
                "(regenerated or re-ruled by a newer evalkit): its groups are not the current split's; choose another --out"
            )
        version = cfg.score_definition.version
        if previous.metric_version != version:
            raise RunDirError(
                f"{out} was scored under {previous.metric_version}, but {cfg.score_definition.name} is now {version}: "
                "its groups would not be scored alike; choose another --out"
            )
    planner = planner_process(cfg)
    try:
        if status:
            status(f"starting the agent {cfg.agent}")
        started = time.perf_counter()
        agent_name = planner.start().name  # AgentError, before anything is written, when it cannot be built or started
        if status:
            status(f"{agent_name} started in {time.perf_counter() - started:.1f} s")
        if cfg.workers > 1 or backend != "local":
            planner.close()  # each worker starts its own
            planner = None
        split_dir = (prepare_split or ensure_split)(cfg.split)
        existed = run_dir.holds_anything()
        with run_dir.locked():
            return _play(
                cfg,
                run_dir,
                str(split_dir),
                existed,
                agent_name,
                planner,
                progress,
                backend,
                address,
                summary_extra or {},
            )
    finally:
        if planner is not None:
            planner.close()


class RunFailed(RuntimeError):
    """A run stopped before its end for a reason outside any one scene (a worker that cannot start, a full disk);
    the message says why and whether ``--resume`` continues it."""


def _play(
    cfg: RunConfig,
    run_dir: RunDir,
    split_dir: str,
    existed: bool,
    agent_name: str,
    planner,
    progress,
    backend: str,
    address: str | None,
    summary_extra: dict,
) -> RunSummary:
    out = run_dir.path
    run_dir.write_meta(RunMeta.of(cfg))
    probe = make_env(cfg, split_dir)
    ids = probe.group_ids()[: cfg.limit] if cfg.limit else probe.group_ids()
    done = {gid for gid in ids if run_dir.has_group(gid)}
    pending = [g for g in ids if g not in done]
    start = time.perf_counter()
    if progress:
        progress(len(done), len(ids))
    first: list[GroupResult] = []
    try:
        for group in map_groups(cfg, split_dir, str(out), pending, backend, address, planner, probe.lost_group):
            run_dir.write_group(group)
            done.add(group.id)
            if progress:
                progress(len(done), len(ids))
            if len(first) < FAIL_FAST_GROUPS and not existed:
                first.append(group)
                reason = _one_failure(first)
                if reason is not None:
                    raise AllInvalid(f"{cfg.agent}: every scene of the first {len(first)} groups is invalid: {reason}")
    except AllInvalid:
        _discard_fresh(out, existed)
        raise
    except Exception as exc:  # a worker that died or could not start, a full disk: say so, keep what is finished
        kept = len(done) - (len(ids) - len(pending))
        if not existed and not kept:
            _discard_fresh(out, existed)
            raise RunFailed(
                f"{cfg.agent} on {cfg.split}: the run stopped before its first group finished "
                f"({type(exc).__name__}: {exc}); nothing was kept"
            ) from exc
        raise RunFailed(
            f"{cfg.agent} on {cfg.split}: the run stopped after {len(done)} of {len(ids)} groups "
            f"({type(exc).__name__}: {exc}); the finished groups are kept: rerun with --resume to continue"
        ) from exc
    groups = run_dir.groups(ids)
    return write_results(cfg, out, groups, time.perf_counter() - start, agent_name, summary_extra)


def reweighting_source(cfg: RunConfig, other: RunConfig) -> bool:
    """Whether a finished run of ``other`` holds everything a run of ``cfg`` would compute: the same configuration
    but the stage-2 kernel's variance, in NAVSIM mode on two stages. The kernel only weighs the pre-computed
    follow-ups by the stage-1 endpoint; no plan, rollout or scene score depends on it."""
    strip = lambda c: {k: v for k, v in asdict(c).items() if k not in EXECUTION_ONLY + ("kernel_sigma_squared_m2",)}
    return cfg.mode is EvalMode.NAVSIM and cfg.stages == 2 and strip(cfg) == strip(other)


def reweight_run(cfg: RunConfig, source: Path, out: Path) -> RunSummary:
    """A run of ``cfg`` made from the finished run in ``source`` (see :func:`reweighting_source`) by re-weighting
    its follow-ups with ``cfg.kernel_sigma_squared_m2``: the files a full run would write, timings copied."""
    from evalkit.sim.protocol import load_groups, reweighted

    source_summary, source_groups = RunDir(source).summary(), RunDir(source).groups()
    other = source_summary.run_config()
    if not reweighting_source(cfg, other):
        raise RunDirError(f"{source}: its configuration differs from this run's in more than the kernel variance")
    start = time.perf_counter()
    out = Path(out)
    protocol_groups = {g.id: g for g in load_groups(ensure_split(cfg.split), cfg.stages)}
    RunDir(out).write_meta(RunMeta.of(cfg, reweighted_from=str(source)))
    groups = []
    by_id = {g.id: g for g in source_groups}
    for g in [by_id[gid] for gid in protocol_groups if gid in by_id]:  # the run's order: the split's manifest order
        group = reweighted(g, protocol_groups[g.id], cfg.kernel_sigma_squared_m2)
        RunDir(out).write_group(group)
        groups.append(group)
    return write_results(cfg, out, groups, time.perf_counter() - start, source_summary.agent)


def closed_loop_summary(cfg: RunConfig, groups: list[GroupResult]) -> dict:
    """What a closed-loop run's summary adds: the windowed EPDMS, the drive settings and where the worlds came from."""
    from evalkit.metrics.definition import CLS

    windowed = [g.score_windowed for g in groups if g.score_windowed is not None]
    sources: dict[str, int] = {}
    for g in groups:
        source = (g.drive or {}).get("world", "none")
        sources[source] = sources.get(source, 0) + 1
    capped = sum(bool((g.drive or {}).get("horizon_capped_by_log")) for g in groups)
    return {
        "epdms_windowed": float(np.mean(windowed)) if windowed else None,
        "closed_loop": {
            "version": CLS.version,
            "horizon_s": cfg.horizon_s,
            "replan_hz": cfg.replan_hz,
            "window_metric_version": definition(cfg.metric).version,
            "worlds": sources,
            **({"drives_capped_by_log": capped} if capped else {}),
            "planner_calls": int(sum((g.drive or {}).get("planner_calls", 0) for g in groups)),
        },
    }


def write_results(
    cfg: RunConfig,
    out: Path,
    groups: list[GroupResult],
    wall_s: float,
    agent_name: str,
    summary_extra: dict | None = None,
) -> RunSummary:
    """Every result file of the finished ``groups``, ``summary.json`` last (its presence means complete). The budget
    flags come from the stored latencies and this configuration's budget, so a resume may change the budget."""
    groups = budget_flagged(groups, cfg.planner_budget_ms)
    rows = scene_rows(groups)
    write_parquet(out / "scores.parquet", rows)
    atomic_write(out / "scores.csv", navsim_csv(groups).encode())
    means = stage_means(groups)
    metric = cfg.score_definition
    latency = np.array([r["latency_ms"] for r in rows if "latency_ms" in r])
    valid = [r["valid"] for r in rows]
    extra = dict(summary_extra or {})
    notes = split_notes(cfg.split)
    if notes:  # an imported split's sources: what they lack and the rule that stood in
        extra["source_notes"] = notes
    rules = traffic_rules_version(cfg.split)
    if rules:
        extra["traffic_rules_version"] = rules
    if cfg.mode is EvalMode.CLOSED_LOOP:  # a drive's 30 plans are no submission of one plan per scene
        extra.update(closed_loop_summary(cfg, groups))
    summary = RunSummary(
        agent=agent_name,
        split=cfg.split,
        stages=cfg.stages,
        traffic=cfg.traffic.value,
        metric=metric.name,
        score=means["score"],
        score_exact=means.get("score_exact"),
        stage_one=means["stage_one"],
        stage_two=means.get("stage_two"),
        groups=len(groups),
        scenes=len(rows),
        valid_scenes=int(sum(valid)),
        invalid_scenes=int(len(valid) - sum(valid)),
        invalid_reasons=tuple(sorted({r["reason"] for r in rows if not r["valid"]})),
        metric_version=metric.version,
        split_version=split_version(cfg.split),
        config=cfg.to_json(),
        config_hash=cfg.config_hash(),
        environment=provenance.environment(),
        wall_time_s=wall_s,
        planner_latency_ms={
            "p50": float(np.percentile(latency, 50)),
            "p95": float(np.percentile(latency, 95)),
            "max": float(latency.max()),
        }
        if len(latency)
        else {},
        over_budget_calls=int(sum(r.get("over_budget", False) for r in rows)),
        extra=extra,
    )
    if cfg.mode is not EvalMode.CLOSED_LOOP:
        from evalkit.agents.submission import write_submission

        plans = {r.token: r.plan for g in groups for r in g.records if r.plan is not None}
        write_submission(out / "trajectories.json", plans, cfg.agent, cfg.split)
    table = leaderboard_markdown([(agent_name, means)], groups[0].two_stage if groups else False, metric)
    if means.get("score_exact") is not None:
        table += (
            f"\nExact stage 2 (from where the agent's own plan went): {metric.label} {100 * means['score_exact']:.1f}\n"
        )
    if notes:
        table += "\nThe split's sources: " + "; ".join(notes) + ".\n"
    atomic_write(out / "leaderboard.md", table.encode())
    RunDir(out).write_summary(summary)
    return summary
