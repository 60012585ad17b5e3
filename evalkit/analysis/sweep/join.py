"""Joining a sweep's finished cells: one row per cell, every scene in one table, and per axis the marginal EPDMS of
each level with its paired difference against the reference level."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np

from evalkit.analysis.compare import MIN_UNITS_FOR_CI
from evalkit.analysis.stats import bootstrap_ci, welch_ci
from evalkit.analysis.sweep.present import cells_csv, plot_marginals, summary_markdown
from evalkit.analysis.sweep.spec import NOT_SET, Cell, Sweep, value_text
from evalkit.config import RunConfig
from evalkit.core.files import atomic_write
from evalkit.metrics.definition import METRIC_NAMES, METRIC_VERSION
from evalkit.results import provenance
from evalkit.results.rundir import RunDir, write_json
from evalkit.results.tables import write_parquet, write_table


def cell_done(cell_dir: Path, cfg: RunConfig) -> bool:
    """A finished run of ``cfg`` on the current generation of its split, under its metric's current version (an
    older one is played again)."""
    run_dir = RunDir(cell_dir)
    return run_dir.finished and run_dir.summary().config_hash == cfg.config_hash() and run_dir.stale_for(cfg) is None


def _cell_level(sweep: Sweep, cell: Cell, axis: str):
    """The cell's value on an axis: its own, else what the base gave it (so every row is fully keyed)."""
    if axis in cell.params:
        return cell.params[axis]
    if axis.startswith("agent_params."):
        return cell.config.agent_params.get(axis[len("agent_params.") :], NOT_SET)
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
        if cell_done(cell_dir, cell.config):
            loaded[cell.name], per_group[cell.name] = RunDir(cell_dir).summary(), RunDir(cell_dir).group_scores()
            status.setdefault(cell.name, {"status": "done"})
        else:
            status.setdefault(cell.name, {"status": "not run"})
    done = [c for c in sweep.cells if c.name in loaded]
    ref = _reference_cell(sweep, done)
    shared = sorted(set.intersection(*(set(v) for v in per_group.values()))) if per_group else []
    rows, scene_parts = [], []
    for k, cell in enumerate(sweep.cells):
        row = {a: value_text(_cell_level(sweep, cell, a), a) for a in sweep.axes}
        row.update(
            cell=cell.name,
            status=status[cell.name]["status"],
            reason=status[cell.name].get("reason", ""),
            agent=cell.config.agent,
            config_hash=cell.config.config_hash(),
        )
        if cell.name in loaded:
            summary = loaded[cell.name]
            row.update(
                epdms=summary.score,
                groups=summary.groups,
                scenes=summary.scenes,
                invalid_scenes=summary.invalid_scenes,
                wall_time_s=summary.wall_time_s,
            )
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
    atomic_write(out / "cells.csv", cells_csv(rows).encode())
    if scene_parts:
        _write_scenes(out / "scenes.parquet", scene_parts)
    atomic_write(out / "summary.md", summary_markdown(sweep, rows, marginals, ref, len(shared)).encode())
    if done:
        plot_marginals(sweep, marginals, out / "sweep.png")
    record = {
        "name": sweep.name,
        "file": sweep.path,
        "running": False,
        "axes": list(sweep.axes),
        "reference": sweep.reference,
        "cells": [
            {
                "name": c.name,
                "params": c.params,
                "config": asdict(c.config),
                "config_hash": c.config.config_hash(),
                **status[c.name],
            }
            for c in sweep.cells
        ],
        "shared_groups": len(shared),
        "marginals": marginals,
        "metric_version": METRIC_VERSION,
        "environment": provenance.environment(),
    }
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
        # levels by their text: a level may be a list (PDM-Closed's target speeds), which cannot key a dict
        level_of = {c.name: value_text(_cell_level(sweep, c, axis), axis) for c in on_axis}
        levels = list(dict.fromkeys(level_of.values()))
        if len(levels) < 2 or not shared:
            continue
        reference = value_text(sweep.reference[axis], axis) if axis in sweep.reference else levels[0]
        if reference not in levels:
            reference = levels[0]
        members = {level: [c.name for c in on_axis if level_of[c.name] == level] for level in levels}
        by_level = {
            level: np.array([np.mean([per_group[m][g] for m in names]) for g in shared])
            for level, names in members.items()
        }
        entries = []
        for i, level in enumerate(levels):
            v = by_level[level]
            low, high = bootstrap_ci(v, seed=1000 * a + i)
            d = v - by_level[reference]
            dlow, dhigh = bootstrap_ci(d, seed=1000 * a + i + 500)
            # the spread between the level's cells on the shared groups (for a variant axis: over its seeds)
            cell_means = [float(np.mean([per_group[m][g] for g in shared])) for m in members[level]]
            entries.append(
                {
                    "level": level,
                    "cells": len(cell_means),
                    "epdms": float(v.mean()),
                    "ci_low": low,
                    "ci_high": high,
                    "delta": float(d.mean()),
                    "delta_ci_low": dlow,
                    "delta_ci_high": dhigh,
                    "cell_epdms": cell_means,
                    "cell_sd": float(np.std(cell_means, ddof=1)) if len(cell_means) > 1 else math.nan,
                }
            )
        # the group interval holds each cell fixed; over the cells (seeds) themselves a difference must also clear
        # how far a retrained checkpoint moves, which no number of groups averages away
        ref_means = next(e["cell_epdms"] for e in entries if e["level"] == reference)
        for e in entries:
            is_ref = e["level"] == reference
            e["delta_cells_ci_low"], e["delta_cells_ci_high"] = (
                (0.0, 0.0) if is_ref else welch_ci(np.array(e["cell_epdms"]), np.array(ref_means))
            )
        out[axis] = {
            "reference": reference,
            "levels": entries,
            "few_groups": len(shared) < MIN_UNITS_FOR_CI,
        }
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
