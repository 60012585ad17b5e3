"""One environment and one agent, initialised once per worker process (local or Ray), playing whole groups.

A planner that raises, hangs past ``agent_timeout_s`` or returns garbage marks its scene invalid; the group goes on.
"""

from __future__ import annotations

import random
import signal
import sys
import threading
import time
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np

from agents.base import agent_input_from_scene
from agents.registry import resolve_agent
from evalkit.env import PlanFailure, PseudoSimEnv
from evalkit.records import GroupResult


def load_agent(spec: str, params: dict | None = None):
    """The agent of a registry name or ``package.module:Class``, a NAVSIM-shaped one adapted to evalkit's interface
    (:mod:`evalkit.navsim_compat`, imported only then: it needs torch)."""
    agent = resolve_agent(spec, params)
    if callable(getattr(agent, "get_sensor_config", None)):
        from evalkit.navsim_compat import as_evalkit_agent

        agent = as_evalkit_agent(agent)
    return agent


class AgentTimeout(Exception):
    pass


def _on_alarm(signum, frame):
    raise AgentTimeout()


class Worker:
    """One environment and one agent, initialised once per process."""

    def __init__(self, cfg, split_dir: str, out: str | None = None):
        self.cfg, self.out = cfg, out
        self.agent = load_agent(cfg.agent, cfg.agent_params)
        sensors = self.agent.sensor_config() if callable(getattr(self.agent, "sensor_config", None)) else None
        frames = sensors.history_frames if sensors is not None and sensors.cameras else 0
        self.env = PseudoSimEnv(cfg.split, cfg.stages, cfg.traffic, cfg.human_filter, split_dir=split_dir, mode=cfg.mode,
                                cameras=frames, kernel_sigma_squared_m2=cfg.kernel_sigma_squared_m2,
                                frame_cache=cfg.frame_cache)
        if callable(getattr(self.agent, "initialize", None)):
            self.agent.initialize()

    def _plan(self):
        """The agent's plan, or a PlanFailure naming what went wrong; and the call's latency [ms]."""
        scene = self.env.current_scene() if getattr(self.agent, "requires_scene", False) else None
        agent_input = self.env.agent_input()
        use_alarm = (self.cfg.agent_timeout_s and hasattr(signal, "setitimer")
                     and threading.current_thread() is threading.main_thread())  # signals reach the main thread only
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

    def run_group(self, group_id: str) -> GroupResult:
        seed_everything(self.cfg.seed, group_id)
        obs, info = self.env.reset(options={"token": group_id})
        latencies = {}
        done = False
        while not done:
            token = info["token"]
            plan, latencies[token] = self._plan()
            obs, reward, done, truncated, info = self.env.step(plan)
        budget = self.cfg.planner_budget_ms
        group = self.env.finished_group()
        group = group.with_records(replace(r, latency_ms=latencies[r.token],
                                           over_budget=bool(budget is not None and latencies[r.token] > budget))
                                   for r in group.records)
        if self.cfg.record and self.out:
            self._record(group)
        return group

    def _record(self, group: GroupResult) -> None:
        from evalkit.recording import record_scene, wants_recording
        from evalkit.snapshots import snapshot

        stage_two = {"original": "synthetic_now", "previous": "synthetic_prev"}
        forecaster = getattr(self.agent, "forecast", None)
        for rec in group.records:
            if wants_recording(self.cfg.record, rec):
                scene = self.env.scene(rec.token)
                cameras = self.env.camera_frames(scene)
                followups = [(r.start_point, r.weight or 0.0) for r in group.records if r.role == stage_two.get(rec.role)]
                forecast = forecaster(agent_input_from_scene(scene, cameras=cameras)) if callable(forecaster) and cameras else None
                record_scene(Path(self.out) / "recordings" / f"{rec.token}.rrd", scene, rec, self.cfg.traffic, cameras,
                             followups, forecast)
                if rec.first_failure() is not None:
                    snapshot(Path(self.out) / "snapshots" / f"{rec.token}.png", scene, rec, self.cfg.traffic)


def seed_everything(seed: int, group_id: str) -> None:
    """The global generators a planner may draw from, seeded from the run's seed and the group alone."""
    value = zlib.crc32(f"{seed}:{group_id}".encode())
    random.seed(value)
    np.random.seed(value)
    if "torch" in sys.modules:  # a planner that uses torch has imported it; others do not pay for the import
        sys.modules["torch"].manual_seed(value)
