"""The ``evalkit`` command line."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections import Counter
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.table import Table

from evalkit import __version__

console = Console()


def _progress_bar(label: str):
    progress = Progress(TextColumn(label), BarColumn(), TextColumn("{task.completed}/{task.total} logs"),
                        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console, transient=True)
    return progress


def _ensure(name: str, num_logs: int | None = None, workers: int | None = None) -> Path:
    from scenarios.splits import ensure_split, split_config, split_dir

    cfg = split_config(name, num_logs)
    if (split_dir(cfg) / "manifest.json").is_file():
        return split_dir(cfg)
    with _progress_bar(f"generating {name}") as progress:
        task = progress.add_task(name, total=cfg.num_logs)
        return ensure_split(name, num_logs, workers, progress=lambda done, total: progress.update(task, completed=done))


def _manifest(name: str) -> dict:
    return json.loads((_ensure(name) / "manifest.json").read_text())


SCORED_ROLES = {"single", "original"}


def cmd_list(args) -> int:
    from scenarios.splits import FAMILY_ORDER, SPLITS

    names = [args.split] if args.split else list(SPLITS)
    for name in names:
        doc = _manifest(name)
        rows = doc["scenes"]
        scored = [r for r in rows if r["role"] in SCORED_ROLES]
        roles = Counter(r["role"] for r in rows)
        kind = doc["config"]["kind"]
        title = f"{name}  ({kind}; {len(rows)} scene files: " + ", ".join(f"{roles[k]} {k}" for k in sorted(roles)) + ")"
        console.print(title, soft_wrap=True)
        table = Table()
        table.add_column("family", no_wrap=True, min_width=max(len(f) for f in FAMILY_ORDER))
        table.add_column("scored" if kind != "two_stage" else "groups", justify="right")
        for d in ("easy", "medium", "hard"):
            table.add_column(d, justify="right")
        if kind == "two_stage":
            table.add_column("follow-up pairs", justify="right")
        table.add_column("commands (L/S/R)", justify="right")
        for fam in FAMILY_ORDER:
            fam_rows = [r for r in scored if r["family"] == fam]
            diff = Counter(r["difficulty"] for r in fam_rows)
            cmds = Counter(r["command"] for r in fam_rows)
            cells = [fam, str(len(fam_rows))] + [str(diff[d]) for d in ("easy", "medium", "hard")]
            if kind == "two_stage":
                cells.append(str(sum(len(r["followups"]) for r in fam_rows)))
            cells.append(f"{cmds['left']}/{cmds['straight']}/{cmds['right']}")
            table.add_row(*cells)
        console.print(table)
        console.print(f"  cached in {_ensure(name)}\n")
    return 0


def _find_token(token: str):
    from evalkit.core.paths import cache_root

    matches = sorted((cache_root() / "scenarios").glob(f"*/{token}.json"))
    return matches[0] if matches else None


def cmd_show(args) -> int:
    import numpy as np

    from evalkit.core.scene import AGENT_T0_INDEX, agent_times_s, light_times_s
    from evalkit.core.types import TrafficLightState
    from scenarios.schema import load_scene

    path = Path(args.token) if args.token.endswith(".json") else _find_token(args.token)
    if path is None:
        console.print(f"[red]no cached scene with token {args.token!r}[/red]; generate its split first "
                      "(evalkit scenarios generate SPLIT) or pass the path of a scene JSON file")
        return 2
    scene = load_scene(path)
    ident = scene.identity
    console.print(f"[bold]{ident.token}[/bold]  {path}")
    console.print(f"  split {ident.split}, family {ident.family}, difficulty {ident.difficulty}, role {ident.role.value}")
    console.print(f"  log {ident.log_id} at t = {ident.timestamp_us / 1e6:.1f} s; tags: {', '.join(ident.tags) or '-'}")
    for label, value in (("original", ident.original_token), ("previous", ident.previous_token)):
        if value:
            console.print(f"  {label} scene: {value}")
    if ident.followup_tokens:
        console.print(f"  stage-2 follow-ups: {len(ident.followup_tokens)} pairs, e.g. {ident.followup_tokens[0][0]} / {ident.followup_tokens[0][1]}")
    ego = scene.ego
    pose = ego.current_pose
    console.print(f"  ego (rear axle, world): x {pose[0]:.1f} m, y {pose[1]:.1f} m, heading {np.degrees(pose[2]):.0f} deg, "
                  f"speed {ego.history_velocity[-1, 0]:.1f} m/s, accel {ego.history_acceleration[-1, 0]:+.2f} m/s^2, command {ego.driving_command.value}")
    end = ego.future_poses[-1]
    console.print(f"  expert endpoint at 4 s (ego frame): {end[0]:.1f} m ahead, {end[1]:+.1f} m left, heading {np.degrees(end[2]):+.0f} deg")
    m = scene.map
    kinds = Counter(p.kind.value for p in m.polygons)
    console.print(f"  map: {sum(not l.is_connector for l in m.lanes)} lanes, {sum(l.is_connector for l in m.lanes)} connectors, "
                  f"{len(m.route_lane_ids)} on route; polygons: " + ", ".join(f"{v} {k}" for k, v in sorted(kinds.items())))
    names = {s.value: s.name.lower() for s in TrafficLightState}
    for light in scene.traffic_lights:
        times = agent_times_s() if light.is_10hz else light_times_s()
        timeline = " ".join(f"{t:+.1f}:{names[int(s)][0].upper()}" for t, s in zip(times, light.states))
        console.print(f"  light {light.id} ({len(light.lane_ids)} connectors): {timeline}")
    ag = scene.agents
    counts = Counter(t.value for t in ag.types)
    console.print(f"  agents: {ag.num_agents} (" + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())) + ")")
    if ag.num_agents:
        valid0 = ag.valid[:, AGENT_T0_INDEX]
        d = np.hypot(ag.x[:, AGENT_T0_INDEX] - pose[0], ag.y[:, AGENT_T0_INDEX] - pose[1])
        d[~valid0] = np.inf
        for i in np.argsort(d)[:5]:
            if np.isfinite(d[i]):
                console.print(f"    {ag.ids[i]:>8} {ag.types[i].value:<14} {d[i]:6.1f} m away, {ag.speed[i, AGENT_T0_INDEX]:4.1f} m/s")
    return 0


def cmd_export(args) -> int:
    src = _ensure(args.split)
    dest = Path(args.dir)
    dest.mkdir(parents=True, exist_ok=True)
    count = 0
    for path in sorted(src.iterdir()):
        if path.suffix in (".json", ".npz"):
            shutil.copy2(path, dest / path.name)
            count += 1
    console.print(f"exported {count} files of {args.split} to {dest}")
    return 0


def cmd_generate(args) -> int:
    path = _ensure(args.split, args.num_logs, args.workers)
    console.print(f"{args.split}: {path}")
    return 0


def cmd_run(args) -> int:
    from agents.registry import AgentSpecError, parse_params
    from evalkit.backends import RayUnavailable
    from evalkit.runner import RunConfig, RunDirError, run

    try:
        cfg = RunConfig(agent=args.agent, agent_params=parse_params(args.param), split=args.split, stages=args.stages,
                        traffic=args.traffic, mode=args.mode, workers=args.workers, limit=args.limit, agent_timeout_s=args.agent_timeout_s,
                        planner_budget_ms=args.planner_budget_ms, record=args.record, seed=args.seed,
                        kernel_sigma_squared_m2=args.kernel_sigma_squared_m2,
                        human_filter={"auto": None, "on": True, "off": False}[args.human_filter]).validate()
        out = Path(args.out) if args.out else Path("runs") / f"{args.agent.replace(':', '_').replace('/', '_')}-{args.split}-s{args.stages}-{cfg.config_hash()}"
        with _progress_bar(f"{args.agent} on {args.split}") as progress:
            task = progress.add_task("run", total=None)
            summary = run(cfg, out, resume=args.resume, progress=lambda done, total: progress.update(task, completed=done, total=total),
                          backend=args.backend, address=args.address)
    except (AgentSpecError, RunDirError, RayUnavailable, ValueError) as exc:
        console.print(f"[red]error:[/red] {exc}")
        return 2
    console.print((out / "leaderboard.md").read_text(), soft_wrap=True)
    lat = summary["planner_latency_ms"]
    console.print(f"EPDMS {100 * summary['epdms']:.1f} over {summary['groups']} groups; {summary['invalid_scenes']} invalid scenes; "
                  f"planner latency p50 {lat.get('p50', 0):.1f} ms, p95 {lat.get('p95', 0):.1f} ms, max {lat.get('max', 0):.1f} ms"
                  + (f" ({summary['over_budget_calls']} calls over the {args.planner_budget_ms:g} ms budget)" if args.planner_budget_ms else "")
                  + f"; wall {summary['wall_time_s']:.0f} s", soft_wrap=True)
    console.print(f"results in {out}/ (scores.parquet, scores.csv, summary.json, leaderboard.md)")
    return 0


def cmd_score(args) -> int:
    args.agent = "submission"
    args.param = [f"path={Path(args.trajectories).resolve()}", f"trust_pickle={args.trust_pickle}"]
    if args.label:
        args.param.append(f"label={args.label}")
    args.agent_timeout_s, args.planner_budget_ms, args.seed = 30.0, None, 0
    return cmd_run(args)


def cmd_leaderboard(args) -> int:
    from evalkit.results import merged_leaderboard

    try:
        text = merged_leaderboard([Path(d) for d in args.dirs], args.format)
    except ValueError as exc:
        console.print(f"[red]error:[/red] {exc}")
        return 2
    if args.out:
        Path(args.out).write_text(text)
    print(text, end="")
    return 0


def cmd_compare(args) -> int:
    """Paired comparison of two runs; exit 1 when the --fail-if-drop gate trips (a planner's CI check)."""
    from evalkit.compare import CompareError, compare_runs, table_rows, to_junit, to_markdown
    from evalkit.core.files import atomic_write

    try:
        result = compare_runs(Path(args.base), Path(args.new), seed=args.seed, resamples=args.resamples,
                              allow_mismatch=args.allow_mismatch)
    except CompareError as exc:
        console.print(f"[red]error:[/red] {exc}", soft_wrap=True)
        return 2
    if args.fail_if_drop is not None:
        result = result.with_gate(args.fail_if_drop)
    for path, text in ((args.markdown, to_markdown), (args.json, lambda c: c.to_json()), (args.junit, to_junit)):
        if path:
            atomic_write(Path(path), text(result).encode())
    if args.format == "md":
        print(to_markdown(result), end="")
    elif args.format == "json":
        print(result.to_json(), end="")
    else:
        for note in result.notes:
            console.print(f"[yellow]note:[/yellow] {note}", soft_wrap=True)
        from rich import box

        console.print(f"{result.new_agent} vs {result.base_agent} on {result.split}: {result.shared} paired {result.unit}s "
                      "(points; bootstrap 95% CI)", soft_wrap=True)
        table = Table(box=box.SIMPLE_HEAD)
        for k, name in enumerate(["metric", "BASE", "NEW", "delta", "95% CI", "p sign", "p perm", "+/-"]):
            table.add_column(name, justify="left" if k == 0 else "right", no_wrap=True)
        for row in table_rows(result):
            table.add_row(*row)
        Console(width=max(console.width, 110)).print(table)  # 80 columns would truncate the intervals
        console.print(f"resolution: EPDMS interval ±{result.resolution_points():.1f} points; smaller changes are noise "
                      f"on these {result.shared} {result.unit}s", soft_wrap=True)
        worse = [f for f in result.flips if f.new < f.base]
        console.print(f"{len(result.flips)} multiplier flips ({len(worse)} for the worse)"
                      + (": " + ", ".join(f"{f.token} {f.metric.upper()} {f.base:g}->{f.new:g}" for f in worse[:5]) if worse else ""),
                      soft_wrap=True)
        if result.changed:
            console.print("changed most: " + ", ".join(f"{s.token} {100 * s.base:.0f}->{100 * s.new:.0f}" for s in result.changed[:5]),
                          soft_wrap=True)
    if result.gate:
        colour = "red" if result.gate["tripped"] else "green"
        console.print(f"[{colour}]regression gate {'FAILED' if result.gate['tripped'] else 'passed'}:[/{colour}] {result.gate['message']}",
                      soft_wrap=True)
        return 1 if result.gate["tripped"] else 0
    return 0


def cmd_sweep(args) -> int:
    """A grid of runs from a YAML file, resumable, joined into one table with per-axis intervals."""
    from evalkit.backends import RayUnavailable
    from evalkit.sweep import SweepError, load_sweep, run_sweep

    overrides = {k: v for k, v in (("limit", args.limit), ("workers", args.workers)) if v is not None}
    try:
        sweep = load_sweep(Path(args.file), overrides)
    except SweepError as exc:
        console.print(f"[red]error:[/red] {exc}", soft_wrap=True)
        return 2
    out = Path(args.out or Path("runs") / "sweeps" / sweep.name)
    if args.dry_run:
        for cmd in sweep.setup:
            console.print(f"setup: evalkit {' '.join(cmd)}", soft_wrap=True)
        for cell in sweep.cells:
            console.print(f"{out / 'cells' / cell.name}: " + ", ".join(f"{k}={v!r}" for k, v in cell.params.items())
                          + f"  (config {cell.config.config_hash()})", soft_wrap=True)
        console.print(f"{len(sweep.cells)} cells; axes: {', '.join(sweep.axes)}")
        return 0
    try:
        record = run_sweep(sweep, out, backend=args.backend, address=args.address,
                           log=lambda line: console.print(line, soft_wrap=True))
    except (SweepError, RayUnavailable) as exc:
        console.print(f"[red]error:[/red] {exc}", soft_wrap=True)
        return 2
    print((out / "summary.md").read_text(), end="")
    failed = [c["name"] for c in record["cells"] if c["status"] != "done"]
    console.print(f"sweep {sweep.name}: {len(record['cells']) - len(failed)}/{len(record['cells'])} cells done; "
                  f"{out}/ (cells.parquet, cells.csv, scenes.parquet, summary.md, sweep.png, sweep.json)", soft_wrap=True)
    if failed:
        console.print(f"[red]not done:[/red] {', '.join(failed)} (rerun the same command to retry them)", soft_wrap=True)
        return 1
    return 0


def cmd_train_ego_mlp(args) -> int:
    import numpy as np

    from agents.ego_mlp import EgoMLPTrainConfig, scene_features, train_ego_mlp
    from scenarios.schema import load_scene

    if args.config or args.variant:
        console.print("[red]error:[/red] ego-mlp takes --steps, --split, --num-logs and --out only")
        return 2
    cfg = EgoMLPTrainConfig(**({"steps": args.steps} if args.steps is not None else {}))
    directory = _ensure(args.split, args.num_logs)
    pairs = [scene_features(load_scene(p)) for p in sorted(directory.glob("*.json")) if p.name != "manifest.json"]
    features, targets = np.stack([f for f, _ in pairs]), np.stack([t for _, t in pairs])
    out = Path(args.out or "runs/ego-mlp")
    metrics = train_ego_mlp(features, targets, cfg, out)
    console.print(f"checkpoint {out}.safetensors (+ .json): {metrics['samples']} scenes, L1 {metrics['l1_train_set']:.3f} m/rad "
                  f"on the training set, {metrics['train_seconds']:.0f} s")
    return 0


def cmd_train(args) -> int:
    import json as _json

    if args.model == "ego-mlp":
        return cmd_train_ego_mlp(args)
    import yaml

    from agents.geowam.data import CLIPS_VERSION
    from evalkit.clips import build_dataset
    from agents.geowam.train import TrainConfig, train
    fields = set(TrainConfig.__dataclass_fields__)
    overrides = {}
    if args.config:
        import agents.geowam

        shipped = Path(agents.geowam.__file__).parent / "configs" / f"{args.config}.yaml"
        if not Path(args.config).is_file() and shipped.is_file():
            args.config = str(shipped)  # a shipped config by name: m64, ablation
        if not Path(args.config).is_file():
            console.print(f"[red]error:[/red] --config {args.config}: no such file (shipped configs: m64, ablation)")
            return 2
        doc = yaml.safe_load(Path(args.config).read_text()) or {}
        if not isinstance(doc, dict):
            console.print(f"[red]error:[/red] {args.config}: expected a mapping of TrainConfig fields")
            return 2
        unknown = sorted(set(doc) - fields)
        if unknown:
            console.print(f"[red]error:[/red] {args.config}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(fields))}")
            return 2
        overrides.update(doc)
    if args.steps is not None:
        overrides["steps"] = args.steps
    if args.variant:
        from agents.geowam.variants import variant_overrides

        try:
            overrides["model"] = {**overrides.get("model", {}), **variant_overrides(args.variant)}
        except KeyError as exc:
            console.print(f"[red]error:[/red] --variant: {exc.args[0]}")
            return 2
    try:
        cfg = TrainConfig(**overrides)
        from agents.geowam.model import GeoWAMConfig

        GeoWAMConfig(**cfg.model)
    except (TypeError, ValueError) as exc:
        console.print(f"[red]error:[/red] {args.config or 'training config'}: {exc}")
        return 2
    directory = _ensure(args.split, args.num_logs)
    paths = sorted(p for p in directory.glob("*.json") if p.name != "manifest.json")
    cache = directory / f"geowam-clips-v{CLIPS_VERSION}.npz"
    with _progress_bar("rendering clips") as progress:
        task = progress.add_task("clips", total=len(paths))
        data = build_dataset(paths, cache, progress=lambda i, n: progress.update(task, completed=i))
    if args.out:
        out = Path(args.out)
    elif args.variant:
        from agents.geowam.variants import variant_checkpoint

        out = variant_checkpoint(args.variant)
    else:
        out = Path("runs/geowam-m64")
    if args.if_missing and out.with_suffix(".safetensors").is_file():
        console.print(f"{out}.safetensors exists; not training again (--if-missing)")
        return 0
    if args.threads:
        import torch

        torch.set_num_threads(args.threads)
    with Progress(TextColumn("training"), BarColumn(), TextColumn("{task.completed}/{task.total} steps  loss {task.fields[loss]:.4f}"),
                  TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(), console=console) as progress:
        task = progress.add_task("train", total=cfg.steps, loss=float("nan"))
        metrics = train(data, cfg, out, progress=lambda i, n, row: progress.update(task, completed=i, loss=row["loss"]))
    console.print(f"checkpoint {out}.safetensors (+ .json, .loss.jsonl); last-50 mean losses {_json.dumps(metrics['mean_last_50'])}")
    return 0


def cmd_geometry_eval(args) -> int:
    from agents.geowam.data import CLIPS_VERSION
    from evalkit.clips import build_dataset
    from agents.geowam.train import CheckpointError, load_checkpoint
    from agents.geowam.variants import resolve_checkpoint
    from evalkit.geometry_eval import evaluate, format_geometry_table

    try:
        model = load_checkpoint(resolve_checkpoint(args.checkpoint, args.variant))
    except (CheckpointError, KeyError, ValueError) as exc:
        console.print(f"[red]error:[/red] {exc.args[0] if isinstance(exc, KeyError) else exc}")
        return 2
    directory = _ensure(args.split)
    rows = [r for r in json.loads((directory / "manifest.json").read_text())["scenes"] if r["role"] in SCORED_ROLES]
    paths = [directory / f"{r['token']}.json" for r in rows]
    cache = directory / f"geowam-clips-v{CLIPS_VERSION}.npz"
    with _progress_bar("rendering clips") as progress:
        task = progress.add_task("clips", total=len(paths))
        data = build_dataset(paths, cache, progress=lambda i, n: progress.update(task, completed=i))
    if args.limit:
        data = {k: v[: args.limit] for k, v in data.items()}
    result = evaluate(model, data)
    print(format_geometry_table(result, args.split), end="")
    if "geowam" not in result["rows"]:
        console.print("(this checkpoint forecasts images, not geometry: only the baselines have a row)")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return 0


def cmd_view(args) -> int:
    """Open (or, without a display, point to) a scene's recording; record it from the run's results if missing."""
    import os
    import subprocess

    run_dir = Path(args.dir)
    path = run_dir / "recordings" / f"{args.token}.rrd"
    if not path.is_file():
        from evalkit.rundir import RunDir

        record = RunDir(run_dir).record(args.token)
        if record is None:
            console.print(f"[red]error:[/red] {run_dir}: no scene {args.token!r} in this run (see {run_dir / 'scores.csv'})")
            return 2
        from evalkit.recording import record_scene
        from scenarios.schema import load_scene

        cfg = json.loads((run_dir / "run.json").read_text())["config"]
        directory = _ensure(cfg["split"])
        scene_file = directory / f"{args.token}.json"
        if not scene_file.is_file():
            console.print(f"[red]error:[/red] {scene_file}: scene not found (exact-mode follow-ups are recorded only during the run: --record)")
            return 2
        record_scene(path, load_scene(scene_file), record, cfg.get("traffic", "reactive"))
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    viewer = shutil.which("rerun")
    if display and viewer and not args.no_viewer:
        subprocess.Popen([viewer, str(path)])
        console.print(f"opened {path} in the rerun viewer")
    else:
        console.print(f"recording: {path}\nopen it where there is a display with `rerun {path}`", soft_wrap=True)
    return 0


def cmd_report(args) -> int:
    from evalkit.report import build_report
    from evalkit.core.files import atomic_write

    try:
        page = build_report([Path(d) for d in args.dirs])
    except ValueError as exc:
        console.print(f"[red]error:[/red] {exc}")
        return 2
    out = Path(args.out or Path(args.dirs[0]) / "report.html")
    atomic_write(out, page.encode())
    console.print(f"report: {out} ({len(page) // 1024} KB, self-contained)")
    return 0


BASELINES = ("human", "pdm-closed", "geowam", "ego-mlp", "constant-velocity", "stop")


def cmd_baselines(args) -> int:
    """Every baseline on one split, resumable, then the merged leaderboard (the README's results table)."""
    from evalkit.results import merged_leaderboard
    from evalkit.runner import RunConfig, run
    from scenarios.splits import split_config

    try:
        kind = split_config(args.split).kind
    except KeyError as exc:
        console.print(f"[red]error:[/red] {exc.args[0]}")
        return 2
    stages = 2 if kind == "two_stage" else 1
    root = Path(args.out or f"runs/baselines-{args.split}")
    dirs = []
    for agent in args.agents or BASELINES:
        out = root / agent
        cfg = RunConfig(agent=agent, split=args.split, stages=stages, workers=args.workers, limit=args.limit)
        summary = run(cfg, out, resume=(out / "run.json").is_file(), backend=args.backend, address=args.address)
        console.print(f"{agent}: EPDMS {100 * summary['epdms']:.1f} ({summary['invalid_scenes']} invalid scenes, {summary['wall_time_s']:.0f} s)")
        dirs.append(out)
    text = merged_leaderboard(dirs, "md")
    (root / "leaderboard.md").write_text(text)
    print(text, end="")
    return 0


def _scoring_and_backend_options(p) -> None:
    p.add_argument("--kernel-sigma-squared-m2", type=float, default=0.1,
                   help="variance of the stage-2 weighting kernel [m^2] (NAVSIM: 0.1)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local worker processes, or actors on a Ray cluster (same result files)")
    p.add_argument("--address", help="Ray cluster address (default: start a local Ray with --workers cores)")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="evalkit", description="NAVSIM-style pseudo-closed-loop evaluation on highway-env worlds")
    parser.add_argument("--version", action="version", version=f"evalkit {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("run", help="evaluate an agent on a split (default: constant-velocity on navhard-mini)")
    from agents.registry import DEFAULT_AGENT

    p.add_argument("--agent", default=DEFAULT_AGENT, help=f"registry name (default {DEFAULT_AGENT}; constant-velocity, human, stop, geowam, submission) or package.module:Class")
    p.add_argument("--param", action="append", default=[], metavar="KEY=VALUE", help="agent constructor parameter (repeatable)")
    p.add_argument("--split", default="navhard-mini")
    p.add_argument("--stages", type=int, choices=(1, 2), default=2)
    p.add_argument("--traffic", choices=("reactive", "log"), default="reactive")
    p.add_argument("--mode", choices=("navsim", "exact"), default="navsim", help="exact: also score stage 2 from where the plan really went")
    p.add_argument("--human-filter", choices=("auto", "on", "off"), default="auto", help="auto: on real frames only, as NAVSIM")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--limit", type=int, help="only the first N groups")
    p.add_argument("--out", help="output directory (default: runs/AGENT-SPLIT-sSTAGES-CONFIGHASH)")
    p.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    p.add_argument("--agent-timeout-s", type=float, default=30.0, help="hard limit per planner call")
    p.add_argument("--planner-budget-ms", type=float, help="mark calls slower than this in the results")
    p.add_argument("--record", choices=("all", "failures"), help="write a rerun recording (.rrd) per scene into OUT/recordings/ and a PNG of each multiplier failure into OUT/snapshots/")
    p.add_argument("--seed", type=int, default=0, help="seeds the global RNGs per group (stochastic planners)")
    _scoring_and_backend_options(p)
    p.set_defaults(func=cmd_run)
    p = sub.add_parser("score", help="score precomputed trajectories (evalkit submission JSON/parquet, or NAVSIM's pickle)")
    p.add_argument("--trajectories", required=True, help="submission file (see agents/submission.py)")
    p.add_argument("--trust-pickle", action="store_true", help="allow reading a NAVSIM submission.pkl (runs code)")
    p.add_argument("--label", help="method name in the leaderboard")
    p.add_argument("--split", default="navhard-mini")
    p.add_argument("--stages", type=int, choices=(1, 2), default=2)
    p.add_argument("--traffic", choices=("reactive", "log"), default="reactive")
    p.add_argument("--human-filter", choices=("auto", "on", "off"), default="auto")
    p.add_argument("--mode", choices=("navsim",), default="navsim", help="exact mode needs a planner, not fixed trajectories")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--limit", type=int)
    p.add_argument("--out")
    p.add_argument("--resume", action="store_true")
    p.add_argument("--record", choices=("all", "failures"), help="write a rerun recording (.rrd) per scene into OUT/recordings/ and a PNG of each multiplier failure into OUT/snapshots/")
    _scoring_and_backend_options(p)
    p.set_defaults(func=cmd_score)
    p = sub.add_parser("train", help="train a learned agent on a split (geowam, ego-mlp)")
    p.add_argument("model", choices=("geowam", "ego-mlp"))
    p.add_argument("--config", help="YAML file of TrainConfig fields (agents/geowam/train.py)")
    p.add_argument("--steps", type=int)
    p.add_argument("--split", default="navtrain")
    p.add_argument("--num-logs", type=int, help="a bigger or smaller navtrain")
    p.add_argument("--variant", help="an ablation variant (agents/geowam/variants.py): no-future, no-stop-grad, rgb-forecast, "
                   "history-1, history-2, front-view, no-ego-status; written where `--param variant=NAME` finds it")
    p.add_argument("--out", help="checkpoint path without extension (default runs/geowam-m64, or the variant's place)")
    p.add_argument("--threads", type=int, help="torch CPU threads (two 1-thread runs side by side beat one 2-thread run)")
    p.add_argument("--if-missing", action="store_true", help="do nothing when the checkpoint already exists (sweep setup)")
    p.set_defaults(func=cmd_train)
    p = sub.add_parser("geometry-eval", help="GeoWAM's future-geometry table (ray depth Abs Rel, delta1) on held-out scenes")
    p.add_argument("--checkpoint", help="checkpoint path without extension (default: the shipped one)")
    p.add_argument("--variant", help="a trained variant (agents/geowam/variants.py)")
    p.add_argument("--split", default="navtest-mini", help="held-out split (default navtest-mini)")
    p.add_argument("--limit", type=int, help="only the first N clips")
    p.add_argument("--out", help="also write the table as JSON")
    p.set_defaults(func=cmd_geometry_eval)
    p = sub.add_parser("report", help="a self-contained HTML report of one or more runs")
    p.add_argument("dirs", nargs="+", help="run directories (comparable: same split kind and metric version)")
    p.add_argument("--out", help="HTML file (default DIR/report.html of the first run)")
    p.set_defaults(func=cmd_report)
    p = sub.add_parser("view", help="open a scene's rerun recording (made from the run's results if missing)")
    p.add_argument("dir", help="a run directory")
    p.add_argument("token", help="scene token (see scores.csv)")
    p.add_argument("--no-viewer", action="store_true", help="only write / print the recording's path")
    p.set_defaults(func=cmd_view)
    p = sub.add_parser("baselines", help="run every baseline on a split (resumable) and print the merged leaderboard")
    p.add_argument("--split", default="navhard-mini")
    p.add_argument("--agents", nargs="+", help=f"a subset (default: {' '.join(BASELINES)})")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--limit", type=int, help="only the first N groups")
    p.add_argument("--out", help="root directory (default runs/baselines-SPLIT); one run directory per agent")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (default: a local Ray)")
    p.set_defaults(func=cmd_baselines)
    p = sub.add_parser("compare", help="paired comparison of two runs with bootstrap intervals; a regression gate for CI")
    p.add_argument("base", help="run directory of the reference (e.g. the main branch's planner)")
    p.add_argument("new", help="run directory of the candidate")
    p.add_argument("--fail-if-drop", type=float, metavar="POINTS",
                   help="exit 1 when EPDMS fell by more than POINTS (x 100) and the 95%% interval lies below zero")
    p.add_argument("--format", choices=("table", "md", "json"), default="table", help="what to print")
    p.add_argument("--markdown", metavar="FILE", help="also write the markdown report")
    p.add_argument("--json", metavar="FILE", help="also write every number as JSON")
    p.add_argument("--junit", metavar="FILE", help="also write JUnit XML (one test case: the gate)")
    p.add_argument("--seed", type=int, default=0, help="bootstrap / permutation seed (same seed, same intervals)")
    p.add_argument("--resamples", type=int, default=10_000)
    p.add_argument("--allow-mismatch", action="store_true", help="compare runs of different splits or metric versions anyway")
    p.set_defaults(func=cmd_compare)
    p = sub.add_parser("sweep", help="a declarative grid of runs (YAML), resumable, joined with per-axis intervals")
    p.add_argument("file", help="sweep file (see sweeps/ and evalkit/sweep.py)")
    p.add_argument("--out", help="sweep directory (default runs/sweeps/NAME)")
    p.add_argument("--workers", type=int, help="override every cell's worker count")
    p.add_argument("--limit", type=int, help="override every cell's group limit (a quick look; other cells than the full sweep)")
    p.add_argument("--backend", choices=("local", "ray"), default="local")
    p.add_argument("--address", help="Ray cluster address (default: a local Ray)")
    p.add_argument("--dry-run", action="store_true", help="print the setup commands and cells, run nothing")
    p.set_defaults(func=cmd_sweep)
    p = sub.add_parser("leaderboard", help="merge run directories into one ranked table")
    p.add_argument("dirs", nargs="+")
    p.add_argument("--format", choices=("md", "latex", "csv"), default="md")
    p.add_argument("--out", help="also write the table to this file")
    p.set_defaults(func=cmd_leaderboard)
    scen = sub.add_parser("scenarios", help="built-in scenario splits").add_subparsers(dest="action", required=True)
    p = scen.add_parser("list", help="splits, families and counts (generates missing splits)")
    p.add_argument("--split", help="only this split")
    p.set_defaults(func=cmd_list)
    p = scen.add_parser("show", help="a readable summary of one scene")
    p.add_argument("token", help="scene token (searched in cached splits) or path to a scene JSON")
    p.set_defaults(func=cmd_show)
    p = scen.add_parser("export", help="copy a split's scene files to a directory")
    p.add_argument("split")
    p.add_argument("dir")
    p.set_defaults(func=cmd_export)
    p = scen.add_parser("generate", help="generate (or find cached) a split")
    p.add_argument("split")
    p.add_argument("--num-logs", type=int, help="override the split's number of logs (e.g. a bigger navtrain)")
    p.add_argument("--workers", type=int, help="worker processes (default: up to 2)")
    p.set_defaults(func=cmd_generate)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyError as exc:
        console.print(f"[red]error:[/red] {exc.args[0]}")
        return 2


if __name__ == "__main__":
    sys.exit(main())
