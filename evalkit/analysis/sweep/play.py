"""Playing a sweep: its setup commands, then every cell not yet finished (from a shipped archive, re-weighted from a
sibling cell, or run), one failing cell never stopping the others."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path

from evalkit.analysis.sweep.join import cell_done, write_sweep_outputs
from evalkit.analysis.sweep.present import few_groups_warning
from evalkit.analysis.sweep.spec import Cell, Sweep, SweepError
from evalkit.config import RunConfig
from evalkit.results import archive as cell_archive
from evalkit.results.rundir import RunDir, write_json
from evalkit.run.runner import reweight_run, reweighting_source, run


def _run_setup(sweep: Sweep, log) -> None:
    """Setup commands as ``python -m evalkit.cli ...`` subprocesses, ``setup_workers`` at a time. They are
    independent, so all of them run; then any failure stops the sweep (the cells need what setup makes)."""
    if not sweep.setup:
        return

    def one(argv):
        log(f"setup: evalkit {' '.join(argv)}")
        start = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "evalkit.cli", *argv], capture_output=True, text=True)
        log(f"setup: evalkit {' '.join(argv)}: exit {done.returncode} after {time.perf_counter() - start:.0f} s")
        return argv, done

    failures = []
    with ThreadPoolExecutor(max_workers=sweep.setup_workers) as pool:
        for argv, done in pool.map(one, sweep.setup):
            if done.returncode != 0:
                tail = (done.stdout + done.stderr).strip().splitlines()[-5:]
                failures.append(f"`evalkit {' '.join(argv)}` failed (exit {done.returncode}): " + " | ".join(tail))
    if failures:
        raise SweepError("setup: " + "; ".join(failures))


def shipped_archive(sweep: Sweep, cell: Cell) -> Path | None:
    """Where the sweep ships ``cell``'s finished run (None for a sweep without a results folder)."""
    return Path(sweep.results) / f"{cell.name}{cell_archive.SUFFIX}" if sweep.results else None


def _from_shipped(sweep: Sweep, cell: Cell, cell_dir: Path, cfg: RunConfig, log) -> str | None:
    """Unpack the cell's shipped archive into ``cell_dir`` when there is one of this very configuration and split
    generation and the cell has no run of its own there; returns the archive's path, None when nothing was taken."""
    archive = shipped_archive(sweep, cell)
    if archive is None or not archive.is_file() or RunDir(cell_dir).holds_anything():
        return None
    shutil.rmtree(cell_dir, ignore_errors=True)  # at most a lock left by a killed writer
    try:
        run_dir = cell_archive.unpack(archive, cell_dir)
    except cell_archive.ArchiveError as exc:
        log(f"{cell.name}: shipped result ignored: {exc}")
        return None
    if not cell_done(cell_dir, cfg):
        why = (
            f"of configuration {run_dir.summary().config_hash}, not {cfg.config_hash()}"
            if run_dir.summary().config_hash != cfg.config_hash()
            else run_dir.stale_for(cfg)
        )
        shutil.rmtree(cell_dir)
        log(f"{cell.name}: shipped result {archive} is {why}: ignored, the cell is played")
        return None
    return str(archive)


def run_sweep(
    sweep: Sweep,
    out: Path,
    backend: str = "local",
    address: str | None = None,
    log=print,
    shipped: bool = True,
    pack: bool = False,
    shipped_only: bool = False,
) -> dict:
    """Run every cell not yet finished in ``out`` and write the joined outputs; returns the sweep record.

    ``shipped``: take a cell not finished in ``out`` from the sweep's shipped results when they hold it. ``pack``:
    write every finished cell into the shipped results (as each finishes, so an interrupted sweep keeps what it
    did). ``shipped_only``: play nothing; a cell neither finished in ``out`` nor shipped stays "not shipped". The
    setup commands run before the first cell that is played (a sweep read back from its shipped results trains
    nothing)."""
    out = Path(out)
    if pack and not sweep.results:
        raise SweepError(f"{sweep.path}: --pack: the sweep file names no results folder (add `results: FOLDER`)")
    (out / "cells").mkdir(parents=True, exist_ok=True)
    status, playing = {}, {}  # playing: set once the setup has run, with the Ray session's stop (if any)

    def start_playing():  # once, before the first played cell: what only playing needs
        if playing:
            return
        _run_setup(sweep, log)
        playing["stop"] = lambda: None
        if backend == "ray":
            from evalkit.run.ray_session import ray_session

            playing["stop"] = ray_session(address, max(c.config.workers for c in sweep.cells))  # one Ray, every cell

    def packed(cell, cell_dir):
        if pack:
            archive = shipped_archive(sweep, cell)
            if cell_archive.pack(cell_dir, archive, sweep.pack):
                log(f"{cell.name}: packed into {archive}")

    def progress():  # a long sweep can be watched: sweep.json says what is done while it runs
        write_json(
            out / "sweep.json",
            {
                "name": sweep.name,
                "file": sweep.path,
                "running": True,
                "cells": [
                    {"name": c.name, "params": c.params, **status.get(c.name, {"status": "pending"})}
                    for c in sweep.cells
                ],
            },
        )

    try:
        for k, cell in enumerate(sweep.cells):
            progress()
            cell_dir = out / "cells" / cell.name
            cfg = replace(cell.config, frame_cache=str(out / "frames"))
            if cell_done(cell_dir, cfg):
                status[cell.name] = {"status": "done", "resumed": True}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: finished earlier")
                packed(cell, cell_dir)
                continue
            archive = _from_shipped(sweep, cell, cell_dir, cfg, log) if shipped else None
            if archive is not None:
                status[cell.name] = {"status": "done", "shipped": archive}
                log(
                    f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * RunDir(cell_dir).summary().score:.1f} "
                    f"(shipped result, {archive})"
                )
                continue
            if shipped_only:
                status[cell.name] = {"status": "not shipped", "reason": "no shipped result (--shipped-only)"}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: not shipped (--shipped-only: not played)")
                continue
            old = RunDir(cell_dir).stale_for(cfg) if RunDir.is_run(cell_dir) else None
            if old is not None:  # an older generation of the split or of the metric: kept aside, played again
                aside = cell_dir.with_name(f"{cell.name}.stale-{time.strftime('%Y%m%dT%H%M%S')}")
                cell_dir.rename(aside)
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: was {old}; moved to cells/{aside.name}")
            start = time.perf_counter()
            source = next(
                (
                    out / "cells" / c.name
                    for c in sweep.cells[:k]
                    if status.get(c.name, {}).get("status") == "done" and reweighting_source(cfg, c.config)
                ),
                None,
            )
            if source is None:
                start_playing()  # outside the cell's own failures: a failing setup stops the sweep
            try:
                if source is not None:  # only the kernel variance differs: re-weigh a finished cell, simulate nothing
                    summary = reweight_run(cfg, source, cell_dir)
                    status[cell.name] = {"status": "done", "reweighted_from": source.name}
                    log(
                        f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * summary.score:.1f} (re-weighted from {source.name})"
                    )
                    packed(cell, cell_dir)
                    continue
                summary = run(cfg, cell_dir, resume=RunDir.is_run(cell_dir), backend=backend, address=address)
            except Exception as exc:  # one failing cell (a missing checkpoint, a broken agent) never stops the sweep
                status[cell.name] = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: FAILED: {exc}")
                continue
            status[cell.name] = {"status": "done", "wall_s": time.perf_counter() - start}
            log(
                f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * summary.score:.1f} ({time.perf_counter() - start:.0f} s)"
            )
            packed(cell, cell_dir)
    finally:
        if playing:
            playing["stop"]()
    record = write_sweep_outputs(sweep, out, status)
    if few_groups_warning(record["shared_groups"]):
        log(f"warning: {few_groups_warning(record['shared_groups'])}")
    return record
