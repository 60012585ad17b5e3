"""``evalkit view DIR TOKEN``: a scene's rerun recording, made from the run's results when it was not recorded."""

from __future__ import annotations

import shutil
from pathlib import Path

from evalkit.commands.common import console, ensure_split, error
from evalkit.results.rundir import RunDir


def add_parser(sub) -> None:
    p = sub.add_parser("view", help="open a scene's rerun recording (made from the run's results if missing)")
    p.add_argument("dir", help="a run directory")
    p.add_argument("token", help="scene token (see scores.csv)")
    p.add_argument("--no-viewer", action="store_true", help="only write / print the recording's path")
    p.set_defaults(func=main)


def main(args) -> int:
    """Open (or, without a display, point to) a scene's recording; record it from the run's results if missing."""
    import os
    import subprocess

    run_dir = Path(args.dir)
    if not RunDir.is_run(run_dir):
        return error(f"{run_dir}: no run.json (is it an evalkit run directory?)")
    path = run_dir / "recordings" / f"{args.token}.rrd"
    if not path.is_file():
        record = RunDir(run_dir).record(args.token)
        if record is None:
            return error(f"{run_dir}: no scene {args.token!r} in this run (see {run_dir / 'scores.csv'})")
        from evalkit.scenarios.schema import load_scene
        from evalkit.viz.recording import record_scene

        cfg = RunDir(run_dir).config()
        if cfg.get("mode") == "closed-loop":  # a drive is driven again, not replayed from one plan
            from evalkit.run.worker import record_drive_again

            path = record_drive_again(run_dir, record.group)
        else:
            scene_file = ensure_split(cfg["split"]) / f"{args.token}.json"
            if not scene_file.is_file():
                return error(
                    f"{scene_file}: scene not found (exact-mode follow-ups are recorded only during the run: --record)"
                )
            record_scene(path, load_scene(scene_file), record, cfg.get("traffic", "reactive"))
    display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    viewer = shutil.which("rerun")
    if display and viewer and not args.no_viewer:
        subprocess.Popen([viewer, str(path)])
        console.print(f"opened {path} in the rerun viewer")
    else:
        console.print(f"recording: {path}\nopen it where there is a display with `rerun {path}`", soft_wrap=True)
    return 0
