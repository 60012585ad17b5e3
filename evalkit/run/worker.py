"""One environment per worker process (local or Ray) and its agent in a supervised planner process, playing whole
groups.

A planner that raises, hangs past ``agent_timeout_s``, exits, crashes or returns garbage marks its scene invalid
(:mod:`evalkit.run.planner_process` kills and restarts it); the group goes on.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from evalkit.agents.base import agent_input_from_scene
from evalkit.results.records import UNREADABLE, GroupResult
from evalkit.run.planner_process import PlannerProcess
from evalkit.sim.env import PlanFailure
from evalkit.sim.make import make_env


def planner_process(cfg) -> PlannerProcess:
    return PlannerProcess(cfg.agent, cfg.agent_params, cfg.agent_timeout_s, cfg.agent_init_timeout_s)


class Worker:
    """One environment and one supervised planner process, started once per worker process.

    ``planner``: an already started :class:`PlannerProcess` of ``cfg``'s agent to use (the driver's, with one
    worker), else one is started here (:class:`~evalkit.run.planner_process.AgentError` when it cannot be)."""

    def __init__(self, cfg, split_dir: str, out: str | None = None, planner: PlannerProcess | None = None):
        self.cfg, self.out = cfg, out
        self.planner = planner or planner_process(cfg)
        if self.planner.info is None:
            self.planner.start()
        self.env = make_env(cfg, split_dir, cameras=self.planner.info.history_frames)

    def close(self) -> None:
        self.planner.close()

    def _plan(self):
        """The agent's plan (poses) or a PlanFailure naming what went wrong; and the call's latency [ms]."""
        scene = self.env.current_scene() if self.planner.info.requires_scene else None
        poses, latency_ms = self.planner.plan(
            self.env.agent_input(), scene, self.cfg.seed, self.env.current_scene().token
        )
        return (PlanFailure(poses) if isinstance(poses, str) else poses), latency_ms

    def run_group(self, group_id: str) -> GroupResult:
        obs, info = self.env.reset(options={"token": group_id})
        latencies = {}
        done = bool(info.get("terminated"))
        while not done:
            token = info["token"]
            plan, latencies[token] = self._plan()
            obs, reward, done, truncated, info = self.env.step(plan)
        group = self.env.finished_group()
        if group.closed_loop:  # one drive, many calls: the drive record carries their mean
            mean = sum(latencies.values()) / len(latencies) if latencies else 0.0
            group = group.with_records(replace(r, latency_ms=mean) if r.role == "drive" else r for r in group.records)
        else:
            group = group.with_records(replace(r, latency_ms=latencies.get(r.token, 0.0)) for r in group.records)
        if self.cfg.record and self.out:
            self._record(group)
        return group

    def _record(self, group: GroupResult) -> None:
        from evalkit.viz.recording import record_drive, record_scene, wants_recording
        from evalkit.viz.snapshots import snapshot

        if group.closed_loop:  # one recording of the whole drive
            drive = self.env.drive
            if drive is not None and wants_recording(self.cfg.record, group.scored()):
                record_drive(Path(self.out) / "recordings" / f"{group.id}.rrd", drive, group)
            return

        stage_two = {"original": "synthetic_now", "previous": "synthetic_prev"}
        for rec in group.records:
            if wants_recording(self.cfg.record, rec) and not rec.reason.startswith(UNREADABLE):
                scene = self.env.scene(rec.token)
                cameras = self.env.camera_frames(scene)
                followups = [
                    (r.start_point, r.weight or 0.0) for r in group.records if r.role == stage_two.get(rec.role)
                ]
                forecast = (
                    self.planner.forecast(agent_input_from_scene(scene, cameras=cameras))
                    if self.planner.info.forecasts and cameras
                    else None
                )
                record_scene(
                    Path(self.out) / "recordings" / f"{rec.token}.rrd",
                    scene,
                    rec,
                    self.cfg.traffic,
                    cameras,
                    followups,
                    forecast,
                )
                if rec.first_failure() is not None:
                    snapshot(Path(self.out) / "snapshots" / f"{rec.token}.png", scene, rec, self.cfg.traffic)


def record_drive_again(run_dir, group_id: str) -> Path:
    """The recording of one drive of the closed-loop run in ``run_dir``, made by driving it again with
    ``--record all`` (every step is deterministic, so it is the drive that was scored); the path of the .rrd."""
    from evalkit.config import RunConfig
    from evalkit.results.rundir import RunDir
    from evalkit.scenarios.splits import ensure_split

    run_dir = Path(run_dir)
    path = run_dir / "recordings" / f"{group_id}.rrd"
    if not path.is_file():
        cfg = RunConfig(**{**RunDir(run_dir).config(), "record": "all", "workers": 1})
        worker = Worker(cfg, str(ensure_split(cfg.split)), str(run_dir))
        try:
            worker.run_group(group_id)
        finally:
            worker.close()
    return path
