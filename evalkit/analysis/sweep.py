"""``evalkit sweep SWEEP.yaml``: a declarative grid of runs, joined into one table with per-axis statistics.

A sweep file::

    name: traffic-and-filter          # the output folder's default name (runs/sweeps/NAME)
    base: {agent: constant-velocity, split: navhard-mini}   # RunConfig fields every cell shares
    grid:                             # axes crossed as a product
      traffic: [reactive, log]
      human_filter: [null, false]
    cells:                            # and/or an explicit list (each crossed with the grid)
      - {agent: stop}
      - {agent: geowam, agent_params.variant: no-future}
    reference: {traffic: reactive}    # the level deltas are taken against (default: the first of each axis)
    setup:                            # evalkit commands run once before the cells (e.g. training variants)
      - [train, geowam, --variant, no-future, --config, ablation, --if-missing]
    setup_workers: 2                  # setup commands run side by side
    results: results/traffic-and-filter   # shipped results (relative to this file): one archive per finished cell

Axis names are :class:`~evalkit.config.RunConfig` fields (agent, split, stages, traffic, mode, human_filter,
kernel_sigma_squared_m2, seed, limit, ...) or ``agent_params.NAME``. Every cell is a normal run directory
``OUT/cells/NAME`` named by its parameters, so ``evalkit compare`` and ``evalkit report`` work on cells; a finished
cell is never redone, an interrupted one resumes; a failing cell is recorded with its reason and the sweep goes on.
A sweep with ``results`` takes a cell it has not finished from that folder's ``CELL.tar.xz`` (a finished cell
packed by ``evalkit sweep FILE --pack``) when the archive is of the same configuration hash and split generation,
so a shipped table is read back in seconds and a sweep too long for one machine's session is carried across
sessions cell by cell; ``--no-shipped`` plays every cell again (to check that the shipped scores reproduce).
Cells share one camera-frame cache (``OUT/frames``): what one cell rendered, the next reads. A cell that differs
from a finished one only in ``kernel_sigma_squared_m2`` is made by re-weighting that cell's follow-ups, without
simulating anything (:func:`evalkit.run.runner.reweight_run`).

Outputs: ``cells.parquet`` / ``cells.csv`` (one row per cell keyed by the swept parameters), ``scenes.parquet``
(every scene of every cell), ``summary.md`` (cells with paired deltas against the reference cell; per axis the
marginal mean EPDMS of each level with a bootstrap interval over groups and its paired delta against the reference
level; where a level has several cells, e.g. a variant's seeds, their spread and Welch's interval of the delta over
the cells, which also counts how far a retrained checkpoint moves), ``sweep.png`` (EPDMS against each axis) and ``sweep.json`` (the expanded cells, their status, provenance).
"""

from __future__ import annotations

import csv
import hashlib
import io
import itertools
import json
import math
import re
import shutil
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path

import numpy as np
import yaml

from evalkit.results import archive as cell_archive, provenance
from evalkit.analysis.compare import MIN_UNITS_FOR_CI
from evalkit.core.files import atomic_write, points
from evalkit.results.tables import write_parquet, write_table
from evalkit.results.rundir import RunDir, write_json
from evalkit.config import RunConfig, human_filter_text
from evalkit.run.runner import reweight_run, reweighting_source, run
from evalkit.analysis.stats import bootstrap_ci, welch_ci
from evalkit.metrics.definition import METRIC_NAMES, METRIC_VERSION

TOP_KEYS = ("name", "base", "grid", "cells", "reference", "setup", "setup_workers", "results")
RUN_FIELDS = tuple(f.name for f in fields(RunConfig))
NOT_SWEEPABLE = ("record", "frame_cache")
MAX_NAME = 80
MAX_CELLS = 1000
"""The most cells one sweep file may expand to (a typo in a grid once made 32,000, and a dry run that hung)."""
NOT_SET = "-"
"""The level of an ``agent_params.NAME`` axis in a cell whose agent does not take that parameter."""


class SweepError(ValueError):
    pass


@dataclass(frozen=True)
class Cell:
    name: str
    params: dict
    """The swept parameters of this cell (axis name -> value)."""
    config: RunConfig


@dataclass(frozen=True)
class Sweep:
    path: str
    name: str
    axes: tuple[str, ...]
    """Every parameter some cell sets, in first-seen order: the join keys of the table."""
    cells: tuple[Cell, ...]
    reference: dict = field(default_factory=dict)
    setup: tuple[tuple[str, ...], ...] = ()
    setup_workers: int = 1
    results: str | None = None
    """The folder of this sweep's shipped results (``CELL.tar.xz`` per finished cell), None when it has none."""


def _check_axis(where: str, key: str) -> None:
    if key.startswith("agent_params."):
        if not key[len("agent_params."):]:
            raise SweepError(f"{where}: {key!r}: expected agent_params.NAME")
        return
    if key not in RUN_FIELDS or key in NOT_SWEEPABLE or key == "agent_params":
        allowed = ", ".join(f for f in RUN_FIELDS if f not in NOT_SWEEPABLE + ("agent_params",))
        raise SweepError(f"{where}: unknown parameter {key!r}; expected one of {allowed} or agent_params.NAME")


def _apply(cfg: RunConfig, params: dict) -> RunConfig:
    agent_params = dict(cfg.agent_params)
    direct = {}
    for key, value in params.items():
        if key.startswith("agent_params."):
            if value is None:
                agent_params.pop(key[len("agent_params."):], None)
            else:
                agent_params[key[len("agent_params."):]] = value
        else:
            direct[key] = value
    return replace(cfg, **direct, agent_params=agent_params)


def _value_text(value, axis: str = "") -> str:
    """How a level reads in names and tables; human_filter as the CLI spells it (auto / on / off)."""
    if axis == "human_filter" and value in (None, True, False):
        return human_filter_text(value)
    return "none" if value is None else "true" if value is True else "false" if value is False else str(value)


def _slug(value, axis: str = "") -> str:
    return re.sub(r"[^A-Za-z0-9.+-]+", "-", _value_text(value, axis)).strip("-") or "x"


def cell_name(params: dict) -> str:
    """A readable folder name from the parameters (``traffic-log_human_filter-off``), hashed when too long."""
    if not params:
        return "base"
    name = "_".join(f"{_slug(k.removeprefix('agent_params.'))}-{_slug(v, k)}" for k, v in params.items())
    if len(name) > MAX_NAME:
        digest = hashlib.sha256(json.dumps(params, sort_keys=True, default=str).encode()).hexdigest()[:8]
        name = f"{name[:MAX_NAME - 9]}_{digest}"
    return name


def load_sweep(path: Path, overrides: dict | None = None) -> Sweep:
    """Parse and validate a sweep file; every error names the file and the key. ``overrides`` (e.g. ``limit``,
    ``workers``) replace base fields in every cell."""
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise SweepError(f"{path}: cannot read the sweep file: {exc}") from None
    if not isinstance(doc, dict):
        raise SweepError(f"{path}: expected a mapping with keys {', '.join(TOP_KEYS)}")
    unknown = sorted(set(doc) - set(TOP_KEYS))
    if unknown:
        raise SweepError(f"{path}: unknown key(s) {', '.join(unknown)}; expected {', '.join(TOP_KEYS)}")
    base = doc.get("base") or {}
    if not isinstance(base, dict):
        raise SweepError(f"{path}: base: expected a mapping of RunConfig fields, got {base!r}")
    for key in base:
        if key not in RUN_FIELDS or key in NOT_SWEEPABLE:
            raise SweepError(f"{path}: base.{key}: unknown RunConfig field; expected one of {', '.join(f for f in RUN_FIELDS if f not in NOT_SWEEPABLE)}")
    grid = doc.get("grid") or {}
    if not isinstance(grid, dict):
        raise SweepError(f"{path}: grid: expected a mapping of parameter -> list of values, got {grid!r}")
    for key, values in grid.items():
        _check_axis(f"{path}: grid", key)
        if not isinstance(values, list) or not values:
            raise SweepError(f"{path}: grid.{key}: expected a non-empty list of values, got {values!r}")
    explicit = doc.get("cells")
    if explicit is None:
        explicit = [{}]
    if not isinstance(explicit, list) or not explicit or not all(isinstance(c, dict) for c in explicit):
        raise SweepError(f"{path}: cells: expected a non-empty list of mappings (parameter -> value)")
    for k, c in enumerate(explicit):
        for key in c:
            _check_axis(f"{path}: cells[{k}]", key)
            if key in grid:
                raise SweepError(f"{path}: cells[{k}].{key}: also a grid axis; set it in one place")
    if not grid and explicit == [{}]:
        raise SweepError(f"{path}: neither grid nor cells: nothing to sweep")
    try:
        base_cfg = RunConfig(**base)
        base_cfg = replace(base_cfg, **(overrides or {}))
    except (TypeError, ValueError) as exc:
        raise SweepError(f"{path}: base: {exc}") from None
    count = len(explicit) * math.prod(len(v) for v in grid.values())
    if count > MAX_CELLS:
        raise SweepError(f"{path}: {count} cells ({len(explicit)} cell(s) x grid {' x '.join(str(len(v)) for v in grid.values())}); "
                         f"at most {MAX_CELLS}: split it into several sweeps")
    name = str(doc.get("name") or path.stem)
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name) or ".." in name:
        raise SweepError(f"{path}: name: expected a folder name (letters, digits, '.', '_', '-'; no '/' or '..'), got {name!r}")
    cells, names = [], {}
    for k, c in enumerate(explicit):
        for combo in itertools.product(*grid.values()) if grid else [()]:
            params = dict(c, **dict(zip(grid, combo)))
            try:
                cfg = _apply(base_cfg, params)
            except (TypeError, ValueError) as exc:
                raise SweepError(f"{path}: cells[{k}] {params}: {exc}") from None
            if cfg.metric != "epdms":  # a sweep's tables, marginals and gates are EPDMS's
                raise SweepError(f"{path}: cells[{k}] {params}: metric {cfg.metric!r}: a sweep scores EPDMS only; "
                                 "score a PDMS table with evalkit run --metric pdms per cell")
            cell_id = cell_name(params)
            if cell_id in names:
                raise SweepError(f"{path}: two cells with the same parameters {params} ({cell_id})")
            names[cell_id] = params
            cells.append(Cell(cell_id, params, cfg))
    axes = tuple(dict.fromkeys(k for c in cells for k in c.params))
    reference = doc.get("reference") or {}
    if not isinstance(reference, dict):
        raise SweepError(f"{path}: reference: expected a mapping of axis -> level, got {reference!r}")
    for key, value in reference.items():
        if key not in axes:
            raise SweepError(f"{path}: reference.{key}: not a swept parameter (axes: {', '.join(axes)})")
        if value not in [c.params.get(key) for c in cells]:
            raise SweepError(f"{path}: reference.{key}: no cell has {key} = {value!r}")
    setup = doc.get("setup") or []
    if not isinstance(setup, list) or not all(isinstance(s, list) and s and all(isinstance(a, (str, int, float)) for a in s) for s in setup):
        raise SweepError(f"{path}: setup: expected a list of evalkit command lines, each a list of arguments "
                         "(e.g. [train, geowam, --variant, no-future, --if-missing])")
    setup_workers = doc.get("setup_workers", 1)
    if not isinstance(setup_workers, int) or isinstance(setup_workers, bool) or setup_workers < 1:
        raise SweepError(f"{path}: setup_workers: expected an integer >= 1, got {setup_workers!r}")
    results = doc.get("results")
    if results is not None:
        if not isinstance(results, str) or not results.strip():
            raise SweepError(f"{path}: results: expected a folder path relative to the sweep file, got {results!r}")
        results = str(path.parent / results)
    return Sweep(str(path), name, axes, tuple(cells), reference,
                 tuple(tuple(str(a) for a in s) for s in setup), setup_workers, results)


# --- running -----------------------------------------------------------------------------------------------------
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


def _cell_done(cell_dir: Path, cfg: RunConfig) -> bool:
    """A finished run of ``cfg`` on the current generation of its split (an older one is played again)."""
    run_dir = RunDir(cell_dir)
    return (run_dir.finished and run_dir.summary().config_hash == cfg.config_hash()
            and run_dir.stale_split(cfg.split) is None)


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
    if not _cell_done(cell_dir, cfg):
        why = (f"of configuration {run_dir.summary().config_hash}, not {cfg.config_hash()}"
               if run_dir.summary().config_hash != cfg.config_hash() else f"scored on {run_dir.stale_split(cfg.split)}")
        shutil.rmtree(cell_dir)
        log(f"{cell.name}: shipped result {archive} is {why}: ignored, the cell is played")
        return None
    return str(archive)


def run_sweep(sweep: Sweep, out: Path, backend: str = "local", address: str | None = None, log=print,
              shipped: bool = True, pack: bool = False) -> dict:
    """Run every cell not yet finished in ``out`` and write the joined outputs; returns the sweep record.

    ``shipped``: take a cell not finished in ``out`` from the sweep's shipped results when they hold it. ``pack``:
    write every finished cell into the shipped results (as each finishes, so an interrupted sweep keeps what it
    did)."""
    out = Path(out)
    if pack and not sweep.results:
        raise SweepError(f"{sweep.path}: --pack: the sweep file names no results folder (add `results: FOLDER`)")
    (out / "cells").mkdir(parents=True, exist_ok=True)
    _run_setup(sweep, log)
    stop = lambda: None
    if backend == "ray":
        from evalkit.run.backends import ray_session

        stop = ray_session(address, max(c.config.workers for c in sweep.cells))  # one Ray for every cell
    status = {}

    def packed(cell, cell_dir):
        if pack:
            archive = shipped_archive(sweep, cell)
            if cell_archive.pack(cell_dir, archive):
                log(f"{cell.name}: packed into {archive}")

    def progress():  # a long sweep can be watched: sweep.json says what is done while it runs
        write_json(out / "sweep.json", {"name": sweep.name, "file": sweep.path, "running": True,
                                        "cells": [{"name": c.name, "params": c.params, **status.get(c.name, {"status": "pending"})}
                                                  for c in sweep.cells]})

    try:
        for k, cell in enumerate(sweep.cells):
            progress()
            cell_dir = out / "cells" / cell.name
            cfg = replace(cell.config, frame_cache=str(out / "frames"))
            if _cell_done(cell_dir, cfg):
                status[cell.name] = {"status": "done", "resumed": True}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: finished earlier")
                packed(cell, cell_dir)
                continue
            archive = _from_shipped(sweep, cell, cell_dir, cfg, log) if shipped else None
            if archive is not None:
                status[cell.name] = {"status": "done", "shipped": archive}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * RunDir(cell_dir).summary().score:.1f} "
                    f"(shipped result, {archive})")
                continue
            old = RunDir(cell_dir).stale_split(cfg.split) if RunDir.is_run(cell_dir) else None
            if old is not None:  # scored on an older generation of the split: kept aside, played again
                aside = cell_dir.with_name(f"{cell.name}.stale-{time.strftime('%Y%m%dT%H%M%S')}")
                cell_dir.rename(aside)
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: was scored on {old}; moved to cells/{aside.name}")
            start = time.perf_counter()
            source = next((out / "cells" / c.name for c in sweep.cells[:k] if status.get(c.name, {}).get("status") == "done"
                           and reweighting_source(cfg, c.config)), None)
            try:
                if source is not None:  # only the kernel variance differs: re-weigh a finished cell, simulate nothing
                    summary = reweight_run(cfg, source, cell_dir)
                    status[cell.name] = {"status": "done", "reweighted_from": source.name}
                    log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * summary.score:.1f} (re-weighted from {source.name})")
                    packed(cell, cell_dir)
                    continue
                summary = run(cfg, cell_dir, resume=RunDir.is_run(cell_dir), backend=backend, address=address)
            except Exception as exc:  # one failing cell (a missing checkpoint, a broken agent) never stops the sweep
                status[cell.name] = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
                log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: FAILED: {exc}")
                continue
            status[cell.name] = {"status": "done", "wall_s": time.perf_counter() - start}
            log(f"[{k + 1}/{len(sweep.cells)}] {cell.name}: EPDMS {100 * summary.score:.1f} ({time.perf_counter() - start:.0f} s)")
            packed(cell, cell_dir)
    finally:
        stop()
    record = write_sweep_outputs(sweep, out, status)
    if few_groups_warning(record["shared_groups"]):
        log(f"warning: {few_groups_warning(record['shared_groups'])}")
    return record


# --- joining -----------------------------------------------------------------------------------------------------
def _cell_level(sweep: Sweep, cell: Cell, axis: str):
    """The cell's value on an axis: its own, else what the base gave it (so every row is fully keyed)."""
    if axis in cell.params:
        return cell.params[axis]
    if axis.startswith("agent_params."):
        return cell.config.agent_params.get(axis[len("agent_params."):], NOT_SET)
    return getattr(cell.config, axis)


def _reference_cell(sweep: Sweep, done: list[Cell]) -> Cell | None:
    for cell in done:
        if all(_cell_level(sweep, cell, a) == v for a, v in sweep.reference.items()):
            return cell
    return None


def write_sweep_outputs(sweep: Sweep, out: Path, status: dict | None = None) -> dict:
    status = dict(status or {})
    loaded, per_group = {}, {}  # per finished cell: its summary, and its EPDMS per group
    for cell in sweep.cells:
        cell_dir = out / "cells" / cell.name
        if _cell_done(cell_dir, cell.config):
            loaded[cell.name], per_group[cell.name] = RunDir(cell_dir).summary(), RunDir(cell_dir).group_scores()
            status.setdefault(cell.name, {"status": "done"})
        else:
            status.setdefault(cell.name, {"status": "not run"})
    done = [c for c in sweep.cells if c.name in loaded]
    ref = _reference_cell(sweep, done)
    shared = sorted(set.intersection(*(set(v) for v in per_group.values()))) if per_group else []
    rows, scene_parts = [], []
    for k, cell in enumerate(sweep.cells):
        row = {a: _value_text(_cell_level(sweep, cell, a), a) for a in sweep.axes}
        row.update(cell=cell.name, status=status[cell.name]["status"], reason=status[cell.name].get("reason", ""),
                   agent=cell.config.agent, config_hash=cell.config.config_hash())
        if cell.name in loaded:
            summary = loaded[cell.name]
            row.update(epdms=summary.score, groups=summary.groups, scenes=summary.scenes,
                       invalid_scenes=summary.invalid_scenes, wall_time_s=summary.wall_time_s)
            for stage, means in (("s1", summary.stage_one), ("s2", summary.stage_two or {})):
                for m in METRIC_NAMES + ("epdms",):
                    row[f"{stage}_{m}"] = means.get(m, math.nan)
            if ref is not None and shared:
                d = np.array([per_group[cell.name][g] - per_group[ref.name][g] for g in shared])
                low, high = bootstrap_ci(d, seed=k)
                row.update(delta_vs_reference=float(d.mean()), delta_ci_low=low, delta_ci_high=high)
            scene_parts.append(({**{a: row[a] for a in sweep.axes}, "cell": cell.name}, out / "cells" / cell.name))
        rows.append(row)
    marginals = _marginals(sweep, done, per_group, shared)
    write_parquet(out / "cells.parquet", rows)
    atomic_write(out / "cells.csv", _csv(rows).encode())
    if scene_parts:
        _write_scenes(out / "scenes.parquet", scene_parts)
    atomic_write(out / "summary.md", _summary_md(sweep, rows, marginals, ref, len(shared)).encode())
    if done:
        _plot(sweep, marginals, out / "sweep.png")
    record = {"name": sweep.name, "file": sweep.path, "running": False, "axes": list(sweep.axes), "reference": sweep.reference,
              "cells": [{"name": c.name, "params": c.params, "config": asdict(c.config), "config_hash": c.config.config_hash(),
                         **status[c.name]} for c in sweep.cells],
              "shared_groups": len(shared), "marginals": marginals, "metric_version": METRIC_VERSION,
              "environment": provenance.environment()}
    write_json(out / "sweep.json", record)
    return record


def _marginals(sweep: Sweep, done: list[Cell], per_group: dict, shared: list[str]) -> dict:
    """Per axis with more than one level: each level's mean EPDMS over the cells at that level, as a per-group
    average bootstrapped over groups, its paired per-group difference against the reference level, and the spread
    of the level's cells (on a variant axis whose cells differ in a seed axis: the mean and SD over seeds). Cells
    that do not set an agent parameter (other agents, beside the variants) are not on that parameter's axis."""
    out = {}
    for a, axis in enumerate(sweep.axes):
        on_axis = [c for c in done if not (axis.startswith("agent_params.") and _cell_level(sweep, c, axis) == NOT_SET)]
        levels = list(dict.fromkeys(_cell_level(sweep, c, axis) for c in on_axis))
        if len(levels) < 2 or not shared:
            continue
        reference = sweep.reference.get(axis, levels[0])
        if reference not in levels:
            reference = levels[0]
        members = {level: [c.name for c in on_axis if _cell_level(sweep, c, axis) == level] for level in levels}
        by_level = {level: np.array([np.mean([per_group[m][g] for m in names]) for g in shared])
                    for level, names in members.items()}
        entries = []
        for i, level in enumerate(levels):
            v = by_level[level]
            low, high = bootstrap_ci(v, seed=1000 * a + i)
            d = v - by_level[reference]
            dlow, dhigh = bootstrap_ci(d, seed=1000 * a + i + 500)
            # the spread between the level's cells on the shared groups (for a variant axis: over its seeds)
            cell_means = [float(np.mean([per_group[m][g] for g in shared])) for m in members[level]]
            entries.append({"level": _value_text(level, axis), "cells": len(cell_means),
                            "epdms": float(v.mean()), "ci_low": low, "ci_high": high,
                            "delta": float(d.mean()), "delta_ci_low": dlow, "delta_ci_high": dhigh,
                            "cell_epdms": cell_means,
                            "cell_sd": float(np.std(cell_means, ddof=1)) if len(cell_means) > 1 else math.nan})
        # the group interval holds each cell fixed; over the cells (seeds) themselves a difference must also clear
        # how far a retrained checkpoint moves, which no number of groups averages away
        ref_means = next(e["cell_epdms"] for e in entries if e["level"] == _value_text(reference, axis))
        for e in entries:
            is_ref = e["level"] == _value_text(reference, axis)
            e["delta_cells_ci_low"], e["delta_cells_ci_high"] = ((0.0, 0.0) if is_ref else
                                                                 welch_ci(np.array(e["cell_epdms"]), np.array(ref_means)))
        out[axis] = {"reference": _value_text(reference, axis), "levels": entries, "few_groups": len(shared) < MIN_UNITS_FOR_CI}
    return out


def _write_scenes(path: Path, parts: list[tuple[dict, Path]]) -> None:
    """Every finished cell's ``scores.parquet`` in one table, each row keyed by its cell's swept parameters and name
    (a column the run's own rows have keeps the run's value); columns missing from a cell's rows are null there."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for keys, run_dir in parts:
        table = pq.ParquetFile(run_dir / "scores.parquet").read()
        for name, value in keys.items():
            if name not in table.column_names:
                table = table.append_column(name, pa.array([value] * table.num_rows, pa.string()))
        tables.append(table)
    table = pa.concat_tables(tables, promote_options="default")
    write_table(path, table.select(sorted(table.column_names)))


def _csv(rows: list[dict]) -> str:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    writer = csv.DictWriter(buf, columns, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})
    return buf.getvalue()


def few_groups_warning(shared: int) -> str | None:
    """The warning a sweep over too few shared groups carries: its intervals only restate the values."""
    if shared >= MIN_UNITS_FOR_CI:
        return None
    return (f"only {shared} group(s) shared by every finished cell: the intervals have no width to speak of "
            f"(a bootstrap needs {MIN_UNITS_FOR_CI} or more); run more groups (--limit) before reading them")


def _summary_md(sweep: Sweep, rows: list[dict], marginals: dict, ref: Cell | None, shared: int) -> str:
    lines = [f"# Sweep {sweep.name}", "", f"{len(rows)} cells from `{sweep.path}`; EPDMS in points; intervals are "
             f"bootstrap 95% over the {shared} groups every finished cell scored; the reference cell is "
             f"`{ref.name if ref else '(none finished)'}`.", ""]
    if few_groups_warning(shared):
        lines += [f"**Warning:** {few_groups_warning(shared)}.", ""]
    head = list(sweep.axes) + ["EPDMS", "S1 EPDMS", "S2 EPDMS", "vs reference (95% CI)", "status"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        delta = (f"{100 * r['delta_vs_reference']:+.1f} ({100 * r['delta_ci_low']:+.1f} .. {100 * r['delta_ci_high']:+.1f})"
                 if "delta_vs_reference" in r else "-")
        state = r["status"] + (f": {r['reason']}" if r["reason"] else "")
        lines.append("| " + " | ".join([r[a] for a in sweep.axes] + [points(r.get("epdms")), points(r.get("s1_epdms")),
                                        points(r.get("s2_epdms")), delta, state]) + " |")
    for axis, m in marginals.items():
        lines += ["", f"## {axis} (marginal over the other axes; reference {m['reference']})", "",
                  "| level | cells | EPDMS (95% CI) | vs reference (95% CI over groups) | cells' EPDMS (SD) | "
                  "vs reference (Welch 95% CI over cells) |", "|---|---|---|---|---|---|"]
        for e in m["levels"]:
            spread = ("-" if e["cells"] < 2 else " / ".join(points(x) for x in e["cell_epdms"]) +
                      f" ({100 * e['cell_sd']:.1f})")
            over_cells = ("-" if math.isnan(e["delta_cells_ci_low"]) else
                          f"{100 * e['delta_cells_ci_low']:+.1f} .. {100 * e['delta_cells_ci_high']:+.1f}")
            lines.append(f"| {e['level']} | {e['cells']} | {points(e['epdms'])} ({points(e['ci_low'])} .. {points(e['ci_high'])}) | "
                         f"{100 * e['delta']:+.1f} ({100 * e['delta_ci_low']:+.1f} .. {100 * e['delta_ci_high']:+.1f}) | {spread} | "
                         f"{over_cells} |")
    return "\n".join(lines) + "\n"


def _plot(sweep: Sweep, marginals: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not marginals:
        return
    width = sum(2.4 + 0.35 * len(m["levels"]) for m in marginals.values())
    fig, axes = plt.subplots(1, len(marginals), figsize=(max(5.0, width), 3.8), squeeze=False,
                             gridspec_kw={"width_ratios": [2.4 + 0.35 * len(m["levels"]) for m in marginals.values()]})
    for ax, (axis, m) in zip(axes[0], marginals.items()):
        levels = m["levels"]
        x = np.arange(len(levels))
        y = np.array([100 * e["epdms"] for e in levels])
        spread = np.array([[100 * (e["epdms"] - e["ci_low"]) for e in levels], [100 * (e["ci_high"] - e["epdms"]) for e in levels]])
        ref_mean = y[[e["level"] for e in levels].index(m["reference"])]
        paired_lo = np.array([ref_mean + 100 * e["delta_ci_low"] for e in levels])
        paired_hi = np.array([ref_mean + 100 * e["delta_ci_high"] for e in levels])
        ax.errorbar(x, y, yerr=spread, fmt="none", ecolor="0.6", elinewidth=1, capsize=3, label="level mean, 95% CI")
        ax.vlines(x, np.minimum(paired_lo, y), np.maximum(paired_hi, y), colors="C0", linewidth=5, alpha=0.6,
                  label="paired vs reference, 95% CI")
        ax.plot(x, y, "o", color="C0")
        ax.set_xlim(-0.5, len(levels) - 0.5)
        ax.set_xticks(x, [e["level"] for e in levels], rotation=30 if len(levels) > 3 else 0, ha="right" if len(levels) > 3 else "center")
        ax.set_title(axis, fontsize=9)
        ax.set_ylabel("EPDMS (95% CI)")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].legend(fontsize=7, loc="best")
    note = "\nWARNING: too few groups, the intervals mean nothing" if any(m.get("few_groups") for m in marginals.values()) else ""
    fig.suptitle(f"sweep {sweep.name}: EPDMS per level\nthin: the level's 95% interval over groups; thick: the paired "
                 "95% interval of its difference to the reference level" + note, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write(path, buf.getvalue())
