"""``evalkit run``: drive an agent through the PseudoSim environment over a split and write the results.

Each group's scene records are written to ``DIR/groups/GROUP.json`` (atomically) as soon as the group is done, so an
interrupted run resumes with ``--resume`` without redoing or losing finished groups. Groups are spread over worker
processes that each build the agent once; the driver alone writes files, in group order, so the same inputs give
identical results whatever the number of workers.
"""

from __future__ import annotations

import hashlib
import json
import signal
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from agents.base import agent_input_from_scene
from agents.registry import DEFAULT_AGENT, resolve_agent
from evalkit import provenance
from evalkit.env import PlanFailure, PseudoSimEnv
from evalkit.results import atomic_write, leaderboard_markdown, navsim_csv, scene_rows, stage_means, write_json, write_parquet
from metrics.epdms import METRIC_VERSION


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

    def config_hash(self) -> str:
        """Everything that can change a score (not the worker count, which must not)."""
        doc = {k: v for k, v in asdict(self).items() if k not in ("workers", "record")}  # neither changes a score
        doc["metric_version"] = METRIC_VERSION
        return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()[:12]


class AgentTimeout(Exception):
    pass


def _on_alarm(signum, frame):
    raise AgentTimeout()


class _Worker:
    """One environment and one agent, initialised once per process."""

    def __init__(self, cfg: RunConfig, split_dir: str, out: str | None = None):
        self.cfg, self.out = cfg, out
        self.agent = resolve_agent(cfg.agent, cfg.agent_params)
        sensors = self.agent.sensor_config() if callable(getattr(self.agent, "sensor_config", None)) else None
        frames = sensors.history_frames if sensors is not None and sensors.cameras else 0
        self.env = PseudoSimEnv(cfg.split, cfg.stages, cfg.traffic, cfg.human_filter, split_dir=split_dir, mode=cfg.mode,
                                cameras=frames)
        if callable(getattr(self.agent, "initialize", None)):
            self.agent.initialize()

    def _plan(self):
        """The agent's plan, or a PlanFailure naming what went wrong; and the call's latency [ms]."""
        scene = self.env.current_scene() if getattr(self.agent, "requires_scene", False) else None
        agent_input = self.env.agent_input()
        use_alarm = self.cfg.agent_timeout_s and hasattr(signal, "setitimer")
        if use_alarm:
            previous = signal.signal(signal.SIGALRM, _on_alarm)
            signal.setitimer(signal.ITIMER_REAL, self.cfg.agent_timeout_s)
        start = time.perf_counter()
        try:
            plan = self.agent.compute_trajectory(agent_input, scene)
        except AgentTimeout:
            plan = PlanFailure(f"agent timed out after {self.cfg.agent_timeout_s:g} s")
        except Exception as exc:  # a failing planner marks the scene invalid and the run goes on
            plan = PlanFailure(f"agent raised {type(exc).__name__}: {exc}")
        finally:
            latency = (time.perf_counter() - start) * 1e3
            if use_alarm:
                signal.setitimer(signal.ITIMER_REAL, 0)
                signal.signal(signal.SIGALRM, previous)
        return plan, latency

    def run_group(self, group_id: str) -> dict:
        obs, info = self.env.reset(options={"token": group_id})
        latencies = {}
        done = False
        while not done:
            token = info["token"]
            plan, latencies[token] = self._plan()
            obs, reward, done, truncated, info = self.env.step(plan)
        group = self.env.finished_group()
        budget = self.cfg.planner_budget_ms
        for rec in group["records"]:
            rec["latency_ms"] = latencies[rec["token"]]
            rec["over_budget"] = bool(budget is not None and rec["latency_ms"] > budget)
        if self.cfg.record and self.out:
            self._record(group)
        return group

    def _record(self, group: dict) -> None:
        from evalkit.recording import record_scene, wants_recording
        from evalkit.snapshots import first_failure, snapshot

        stage_two = {"original": "synthetic_now", "previous": "synthetic_prev"}
        forecaster = getattr(self.agent, "forecast", None)
        for rec in group["records"]:
            if wants_recording(self.cfg.record, rec):
                scene = self.env.scene(rec["token"])
                cameras = self.env.camera_frames(scene)
                followups = [(r["start_point"], r.get("weight") or 0.0) for r in group["records"] if r["role"] == stage_two.get(rec["role"])]
                forecast = forecaster(agent_input_from_scene(scene, cameras=cameras)) if callable(forecaster) and cameras else None
                record_scene(Path(self.out) / "recordings" / f"{rec['token']}.rrd", scene, rec.get("plan"), rec,
                             self.cfg.traffic, cameras, followups, forecast)
                if first_failure(rec) is not None:
                    snapshot(Path(self.out) / "snapshots" / f"{rec['token']}.png", scene, rec, self.cfg.traffic)


_WORKER: _Worker | None = None


def _init(cfg: RunConfig, split_dir: str, out: str) -> None:
    global _WORKER
    _WORKER = _Worker(cfg, split_dir, out)


def _run_group(group_id: str) -> dict:
    return _WORKER.run_group(group_id)


class RunDirError(RuntimeError):
    pass


def run(cfg: RunConfig, out: Path, resume: bool = False, progress=None) -> dict:
    """Run ``cfg`` into ``out``; returns the summary. ``progress(done, total)`` is called after every group."""
    from scenarios.splits import ensure_split

    out = Path(out)
    groups_dir = out / "groups"
    meta_path = out / "run.json"
    if meta_path.exists():
        previous = json.loads(meta_path.read_text())
        if not resume:
            raise RunDirError(f"{out} already holds a run (config {previous['config_hash']}); pass --resume to continue it or choose another --out")
        if previous["config_hash"] != cfg.config_hash():
            raise RunDirError(f"{out} holds a run with another configuration ({previous['config_hash']} != {cfg.config_hash()}); cannot resume it")
    split_dir = ensure_split(cfg.split)
    write_json(meta_path, {"config": asdict(cfg), "config_hash": cfg.config_hash(), "metric_version": METRIC_VERSION})
    probe = PseudoSimEnv(cfg.split, cfg.stages, cfg.traffic, cfg.human_filter, split_dir=str(split_dir))
    ids = probe.group_ids()[: cfg.limit] if cfg.limit else probe.group_ids()
    done: dict[str, dict] = {}
    for gid in ids:
        path = groups_dir / f"{gid}.json"
        if path.is_file():
            done[gid] = json.loads(path.read_text())
    pending = [g for g in ids if g not in done]
    start = time.perf_counter()

    def finished(group):
        write_json(groups_dir / f"{group['id']}.json", group)
        done[group["id"]] = group
        if progress:
            progress(len(done), len(ids))

    if progress:
        progress(len(done), len(ids))
    if pending and cfg.workers > 1:
        with ProcessPoolExecutor(max_workers=cfg.workers, initializer=_init, initargs=(cfg, str(split_dir), str(out))) as pool:
            for group in pool.map(_run_group, pending):
                finished(group)
    elif pending:
        worker = _Worker(cfg, str(split_dir), str(out))
        for gid in pending:
            finished(worker.run_group(gid))
    groups = [done[g] for g in ids]
    return write_results(cfg, out, groups, time.perf_counter() - start, resolve_agent(cfg.agent, cfg.agent_params).name())


def write_results(cfg: RunConfig, out: Path, groups: list[dict], wall_s: float, agent_name: str) -> dict:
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

    plans = {r["token"]: r["plan"] for g in groups for r in g["records"] if r.get("plan") is not None}
    write_submission(out / "trajectories.json", plans, cfg.agent, cfg.split)
    table = leaderboard_markdown([(agent_name, means)], groups[0]["kind"] == "two_stage" if groups else False)
    if means.get("score_exact") is not None:
        table += f"\nExact stage 2 (from where the agent's own plan went): EPDMS {100 * means['score_exact']:.1f}\n"
    atomic_write(out / "leaderboard.md", table.encode())
    return summary
