"""``evalkit debug TOKEN --agent X``: plan one scene and say what happened (sub-metrics, first infractions,
snapshot), the quickest loop while writing a planner."""

from __future__ import annotations

import math
from pathlib import Path

from evalkit.commands.common import console, error


def add_parser(sub) -> None:
    from evalkit.agents.registry import DEFAULT_AGENT

    p = sub.add_parser(
        "debug", help="plan one scene with an agent and print its sub-metrics, first infractions and snapshot"
    )
    p.add_argument("token", help="scene token (searched in cached splits) or path to a scene JSON")
    p.add_argument(
        "--agent", default=DEFAULT_AGENT, help=f"registry name or package.module:Class (default {DEFAULT_AGENT})"
    )
    p.add_argument(
        "--param", action="append", default=[], metavar="KEY=VALUE", help="agent constructor parameter (repeatable)"
    )
    p.add_argument("--traffic", choices=("reactive", "log"), default="reactive")
    p.add_argument("--out", default="runs/debug", help="where the snapshot goes (default runs/debug/TOKEN.png)")
    p.set_defaults(func=main)


def main(args) -> int:
    from rich.table import Table

    from evalkit.agents.base import agent_input_from_scene, call_agent
    from evalkit.agents.checkpoint_io import CheckpointError
    from evalkit.agents.registry import AgentSpecError, parse_params
    from evalkit.commands.scenarios import find_scene_file
    from evalkit.core.constants import SIM_DT_S
    from evalkit.core.types import Trajectory, TrajectoryError
    from evalkit.metrics.api import ScoringOptions, score_plan
    from evalkit.metrics.definition import METRIC_NAMES, MULTIPLIERS
    from evalkit.results.records import scored_record
    from evalkit.run.planner_process import load_agent
    from evalkit.scenarios.schema import SceneFormatError, load_scene
    from evalkit.viz.snapshots import snapshot

    path = find_scene_file(args.token)
    if path is None:
        return error(f"no cached scene with token {args.token!r}; generate its split first or pass a scene JSON path")
    try:
        scene = load_scene(path)
        agent = load_agent(args.agent, parse_params(args.param))
        if callable(getattr(agent, "initialize", None)):
            agent.initialize()
    except (AgentSpecError, CheckpointError, SceneFormatError, ValueError) as exc:
        return error(str(exc))
    sensors = agent.sensor_config() if callable(getattr(agent, "sensor_config", None)) else None
    cameras = ()
    if sensors is not None and sensors.cameras:
        from evalkit.core.sensors.camera import history_steps, render_frames

        cameras = render_frames(scene, history_steps(sensors.history_frames))
    try:
        plan = call_agent(agent, agent_input_from_scene(scene, cameras=cameras), scene)
        trajectory = plan if isinstance(plan, Trajectory) else Trajectory(plan)
        score, _ = score_plan(scene, trajectory, ScoringOptions(traffic=args.traffic))
    except TrajectoryError as exc:
        return error(f"{agent.name()} on {scene.token}: invalid plan: {exc}", 1)
    except Exception as exc:  # the planner's own bug: show it as the run would record it, with the type
        return error(f"{agent.name()} on {scene.token}: agent raised {type(exc).__name__}: {exc}", 1)
    record = scored_record(scene, scene.token, trajectory.poses, score)
    ident = scene.identity
    console.print(
        f"[bold]{agent.name()}[/bold] on {scene.token} ({ident.family}, {ident.difficulty}, {ident.role.value}); "
        f"EPDMS {100 * record.epdms:.1f} (EC needs the scene 0.5 s earlier: left out here)",
        soft_wrap=True,
    )
    table = Table()
    for name in ("metric", "value", "raw", "first failing step", "object", "detail"):
        table.add_column(name, justify="left" if name in ("metric", "object", "detail") else "right")
    for m in METRIC_NAMES:
        value, raw, ev = record.value(m), record.raw.get(m, math.nan), record.evidence[m]
        fmt = lambda v: "-" if not math.isfinite(v) else f"{v:.3f}"
        step = f"{ev.step} ({ev.step * SIM_DT_S:.1f} s)" if ev.step >= 0 else ""
        mark = "[red]" if m in MULTIPLIERS and math.isfinite(value) and value < 1 else ""
        table.add_row(
            f"{mark}{m.upper()}",
            fmt(value),
            fmt(raw) + (" (filtered)" if m in record.filtered else ""),
            step,
            ev.object_id,
            ev.detail,
        )
    console.print(table)
    console.print(
        "plan (ego frame, x m ahead, y m left, heading deg): "
        + "  ".join(f"({p[0]:.1f}, {p[1]:+.1f}, {math.degrees(p[2]):+.0f})" for p in record.plan),
        soft_wrap=True,
    )
    failure = record.first_failure()
    if failure is not None:
        png = snapshot(Path(args.out) / f"{scene.token}.png", scene, record, args.traffic)
        console.print(f"first infraction: {failure[0].upper()} at step {failure[1]}; snapshot {png}")
    else:
        console.print("no multiplier failed")
    return 0
