"""``evalkit compare BASE NEW``: is NEW's EPDMS really different from BASE's, or is it noise?

Pairs the two runs unit by unit on what both scored: groups for two-stage runs (the headline is the mean of group
scores S_g, so groups are the resampling unit), scenes for one-stage runs. For EPDMS and every sub-metric per stage
it gives the mean paired difference with a seeded bootstrap 95% interval (``evalkit.analysis.stats``); for the EPDMS rows the
sign test and the sign-flip permutation test too. Scene by scene it lists the multipliers that flipped (NC 1 -> 0 ...)
and the scenes whose EPDMS moved most. A group-level sub-metric is the mean over that group's scenes of the stage
(stage 2: the kernel-weighted side averages), so the deltas equal the difference of the stage means of
``summary.json`` whenever no scene is invalid.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from evalkit.analysis.stats import DEFAULT_RESAMPLES, PairedTest, bootstrap_ci, paired_test, sign_test
from evalkit.core.files import plain, points
from evalkit.metrics.definition import DEFINITIONS, EPDMS, MetricDefinition, definition
from evalkit.results import provenance
from evalkit.results.records import GroupResult, SceneRecord
from evalkit.results.rundir import RunDir
from evalkit.results.runfiles import RunSummary, comparability
from evalkit.results.tables import side_average

MIN_UNITS_FOR_CI = 5
"""Fewer units than this get no interval: a bootstrap of 1-4 values only restates them."""
FLIP_ROWS = 20
CHANGED_ROWS = 10


class CompareError(ValueError):
    pass


@dataclass(frozen=True)
class MetricDelta:
    metric: str
    """``epdms`` (the headline; ``pdms`` in PDMS runs), ``s1.epdms`` / ``s2.epdms`` (stage means), ``s1.nc`` ...
    ``s2.ec``."""
    base: float
    new: float
    test: PairedTest


@dataclass(frozen=True)
class SceneChange:
    token: str
    group: str
    role: str
    metric: str
    base: float
    new: float


@dataclass(frozen=True)
class Comparison:
    base_dir: str
    new_dir: str
    base_agent: str
    new_agent: str
    split: str
    unit: str
    """"group" (two-stage) or "scene" (one-stage)."""
    shared: int
    only_base: tuple[str, ...]
    only_new: tuple[str, ...]
    seed: int
    resamples: int
    deltas: tuple[MetricDelta, ...]
    flips: tuple[SceneChange, ...]
    """Scenes whose multiplier went from 1 to below 1 or back, or whose plan became (in)valid."""
    changed: tuple[SceneChange, ...]
    """Scenes with the largest |EPDMS change|."""
    provenance: dict = field(default_factory=dict)
    """Both runs' metric versions and config hashes, and the comparing environment (code commit, packages)."""
    by_family: tuple[dict, ...] = ()
    """Per scene family (of the group's scored scene): units, BASE, NEW, paired EPDMS delta and its interval."""
    notes: tuple[str, ...] = ()
    gate: dict = field(default_factory=dict)
    metric: str = "epdms"
    """The score both runs were scored with (``epdms`` or ``pdms``)."""

    def delta(self, metric: str) -> MetricDelta:
        return next(d for d in self.deltas if d.metric == metric)

    @property
    def headline(self) -> MetricDelta:
        """The delta of the runs' score (EPDMS or PDMS)."""
        return self.delta(self.metric)

    def resolution_points(self) -> float:
        """Half the width of the score's interval in points: on these units, smaller changes are not told from
        noise (a guide for choosing ``--fail-if-drop``)."""
        d = self.headline.test
        return 50.0 * (d.ci_high - d.ci_low)

    def with_gate(self, drop_points: float) -> Comparison:
        """Trips when the score fell by more than ``drop_points`` (score x 100) and the interval's upper bound is
        below 0."""
        if (
            isinstance(drop_points, bool)
            or not isinstance(drop_points, (int, float))
            or not math.isfinite(drop_points)
            or drop_points < 0
        ):
            raise CompareError(
                f"--fail-if-drop: expected a finite number of points >= 0, got {drop_points!r} "
                "(a NaN gate could never trip; a negative one trips on no change)"
            )
        d = self.headline.test
        label = definition(self.metric).label
        tripped = bool(d.mean_delta * 100 < -drop_points and d.ci_high < 0)
        why = (
            f"{label} dropped {-100 * d.mean_delta:.2f} points (95% CI {100 * d.ci_low:+.2f} .. {100 * d.ci_high:+.2f}) "
            f"over {d.n} {self.unit}s, more than the allowed {drop_points:g}"
            if tripped
            else f"{label} change {100 * d.mean_delta:+.2f} points (95% CI {100 * d.ci_low:+.2f} .. {100 * d.ci_high:+.2f}): "
            f"not a drop of more than {drop_points:g} points with an interval below zero"
        )
        return replace(self, gate={"drop_points": drop_points, "tripped": tripped, "message": why})

    def to_json(self) -> str:
        doc = asdict(self)
        return json.dumps(plain(doc), indent=1) + "\n"


def group_values(group: GroupResult, metric: MetricDefinition = EPDMS) -> dict[str, float]:
    """The per-unit values a comparison pairs: the group's headline score, and each sub-metric's stage mean."""
    out = {metric.name: float(group.score)}
    keys = metric.names + (metric.name,)
    if group.two_stage:
        for m in keys:
            vals = np.array([r.value(m) for r in group.stage_one()], dtype=np.float64)
            out[f"s1.{m}"] = float(np.nanmean(vals)) if np.isfinite(vals).any() else math.nan
        sides = group.stage_two_sides()
        for m in keys:
            if sides:
                out[f"s2.{m}"] = float(np.mean([side_average(side, m) for side in sides]))
        if group.score_exact is not None:
            out[f"{metric.name}_exact"] = float(group.score_exact)
    else:
        for m in keys:
            out[f"s1.{m}"] = float(group.scored().value(m))
    return out


def _metric_order(keys: set[str], metric: MetricDefinition) -> list[str]:
    order = [metric.name, f"{metric.name}_exact"]
    for stage in ("s1", "s2"):
        order += [f"{stage}.{metric.name}"] + [f"{stage}.{m}" for m in metric.names]
    return [k for k in order if k in keys]


def _scene_index(groups: dict[str, GroupResult]) -> dict[str, SceneRecord]:
    return {r.token: r for g in groups.values() for r in g.records}


def _is_one(value) -> bool:
    return value is not None and math.isfinite(value) and value == 1.0


def _load(run_dir: Path):
    try:
        return RunDir(run_dir).summary(), RunDir(run_dir).groups()
    except ValueError as exc:
        raise CompareError(str(exc)) from None


def _check_comparable(
    base: RunSummary, new: RunSummary, base_dir: Path, new_dir: Path, allow_mismatch: bool
) -> list[str]:
    """The notes a comparison carries; CompareError when the runs are not comparable (a different metric always,
    another split, stage count or metric version unless ``allow_mismatch``)."""
    if base.metric != new.metric:  # not the same quantity: no override
        raise CompareError(
            f"metric differs: {base_dir} was scored with {base.metric}, {new_dir} with {new.metric}; "
            f"runs are compared on one metric only (rerun one of them with --metric {base.metric})"
        )
    mismatch = comparability(base, new, str(base_dir), str(new_dir))
    if mismatch.hard and not allow_mismatch:
        raise CompareError(
            mismatch.hard[0] + ": the scores are not on the same scale or scenes "
            "(pass --allow-mismatch to compare them anyway)"
        )
    return [why + " (compared anyway: --allow-mismatch)" for why in mismatch.hard] + list(mismatch.noted)


def _pair_groups(base_groups: list[GroupResult], new_groups: list[GroupResult], base_dir: Path, new_dir: Path):
    """(base by id, new by id, the shared ids, only in base, only in new, the unit's name)."""
    base_by_id, new_by_id = {g.id: g for g in base_groups}, {g.id: g for g in new_groups}
    if base_groups[0].kind != new_groups[0].kind:
        raise CompareError(f"{base_dir} is a {base_groups[0].kind} run and {new_dir} a {new_groups[0].kind} run")
    unit = "group" if base_groups[0].two_stage else "scene"
    shared = sorted(set(base_by_id) & set(new_by_id))
    if not shared:
        raise CompareError(f"{base_dir} and {new_dir} share no scored {unit}")
    only_base = tuple(sorted(set(base_by_id) - set(new_by_id)))
    only_new = tuple(sorted(set(new_by_id) - set(base_by_id)))
    return base_by_id, new_by_id, shared, only_base, only_new, unit


def _metric_deltas(
    base_vals: list[dict], new_vals: list[dict], metric: MetricDefinition, seed: int, resamples: int
) -> list[MetricDelta]:
    """Every metric both runs have, paired over the units: the headline score with the full paired test, each
    sub-metric with an interval and a sign test (the slower permutation test only where the gate looks)."""
    keys = set(base_vals[0]) & set(new_vals[0])
    deltas = []
    for k, key in enumerate(_metric_order(keys, metric)):
        b = np.array([v.get(key, math.nan) for v in base_vals])
        n = np.array([v.get(key, math.nan) for v in new_vals])
        if key.split(".")[-1] in (metric.name, f"{metric.name}_exact"):
            test = paired_test(b, n, seed + k, resamples)
        else:
            d = n - b
            d = d[np.isfinite(d)]
            low, high = bootstrap_ci(d, seed + k, resamples)
            test = PairedTest(
                len(d),
                float(d.mean()) if len(d) else math.nan,
                low,
                high,
                sign_test(d),
                math.nan,
                int((d > 0).sum()),
                int((d < 0).sum()),
            )
        deltas.append(
            MetricDelta(
                key,
                float(np.nanmean(b)) if np.isfinite(b).any() else math.nan,
                float(np.nanmean(n)) if np.isfinite(n).any() else math.nan,
                test,
            )
        )
    return deltas


def _scene_changes(base_scenes: dict, new_scenes: dict, metric: MetricDefinition):
    """(flips: a scene's validity or a multiplier's pass/fail changed, regressions first; changed: the scenes whose
    score moved, largest first)."""
    flips, changed = [], []
    for token in sorted(set(base_scenes) & set(new_scenes)):
        b, n = base_scenes[token], new_scenes[token]
        where = dict(token=token, group=b.group, role=b.role)
        if b.valid != n.valid:
            flips.append(SceneChange(**where, metric="valid", base=float(b.valid), new=float(n.valid)))
        for m in metric.multipliers:
            if b.valid and n.valid and _is_one(b.value(m)) != _is_one(n.value(m)):
                flips.append(SceneChange(**where, metric=m, base=b.value(m), new=n.value(m)))
        if b.epdms != n.epdms:
            changed.append(SceneChange(**where, metric=metric.name, base=float(b.epdms), new=float(n.epdms)))
    changed.sort(key=lambda c: (-abs(c.new - c.base), c.token))
    flips.sort(key=lambda c: (c.new >= c.base, c.token, c.metric))
    return flips, changed


def _family_deltas(
    families: list[str],
    base_vals: list[dict],
    new_vals: list[dict],
    metric: MetricDefinition,
    seed: int,
    resamples: int,
) -> list[dict]:
    """The headline score's paired difference per scene family (an interval where the family has enough units)."""
    out = []
    for k, fam in enumerate(sorted(set(families))):
        idx = [i for i, f in enumerate(families) if f == fam]
        b = np.array([base_vals[i][metric.name] for i in idx])
        n = np.array([new_vals[i][metric.name] for i in idx])
        low, high = (
            bootstrap_ci(n - b, seed + 100 + k, resamples) if len(idx) >= MIN_UNITS_FOR_CI else (math.nan, math.nan)
        )
        out.append(
            {
                "family": fam,
                "units": len(idx),
                "base": float(b.mean()),
                "new": float(n.mean()),
                "delta": float((n - b).mean()),
                "ci_low": low,
                "ci_high": high,
            }
        )
    return out


def compare_runs(
    base_dir: Path, new_dir: Path, seed: int = 0, resamples: int = DEFAULT_RESAMPLES, allow_mismatch: bool = False
) -> Comparison:
    """Pair two finished run directories; raises :class:`CompareError` (saying why) when they are not comparable."""
    (base, base_groups), (new, new_groups) = _load(base_dir), _load(new_dir)
    notes = _check_comparable(base, new, base_dir, new_dir, allow_mismatch)
    metric = definition(base.metric)
    base_by_id, new_by_id, shared, only_base, only_new, unit = _pair_groups(base_groups, new_groups, base_dir, new_dir)
    if only_base or only_new:
        notes.append(
            f"compared on the {len(shared)} {unit}s both runs scored; {len(only_base)} only in BASE, "
            f"{len(only_new)} only in NEW are left out"
        )
    base_vals = [group_values(base_by_id[g], metric) for g in shared]
    new_vals = [group_values(new_by_id[g], metric) for g in shared]
    deltas = _metric_deltas(base_vals, new_vals, metric, seed, resamples)
    flips, changed = _scene_changes(
        _scene_index({g: base_by_id[g] for g in shared}), _scene_index({g: new_by_id[g] for g in shared}), metric
    )
    by_family = _family_deltas(
        [base_by_id[g].scored().family for g in shared], base_vals, new_vals, metric, seed, resamples
    )
    provenance_of = {
        "base": {"metric_version": base.metric_version, "config_hash": base.config_hash},
        "new": {"metric_version": new.metric_version, "config_hash": new.config_hash},
        "environment": provenance.environment(),
    }
    return Comparison(
        str(base_dir),
        str(new_dir),
        base.agent,
        new.agent,
        base.split,
        unit,
        len(shared),
        only_base,
        only_new,
        seed,
        resamples,
        tuple(deltas),
        tuple(flips),
        tuple(changed[:CHANGED_ROWS]),
        provenance_of,
        tuple(by_family),
        tuple(notes),
        metric=metric.name,
    )


# --- presentation ------------------------------------------------------------------------------------------------
def _p(v: float) -> str:
    return "-" if v is None or not math.isfinite(v) else (f"{v:.3f}" if v >= 0.001 else "<0.001")


def _label(metric: str) -> str:
    if metric.removesuffix("_exact") in DEFINITIONS:
        label = DEFINITIONS[metric.removesuffix("_exact")].label
        return label + (" (exact stage 2)" if metric.endswith("_exact") else "")
    stage, name = metric.split(".")
    return f"{'S1' if stage == 's1' else 'S2'} {name.upper()}"


def table_rows(c: Comparison) -> list[list[str]]:
    """Rows of the metric table: metric, BASE, NEW, delta, 95% CI, sign p, permutation p, better/worse units."""
    return [
        [
            _label(d.metric),
            points(d.base, 2),
            points(d.new, 2),
            points(d.test.mean_delta, 2, True),
            f"{points(d.test.ci_low, 2, True)} .. {points(d.test.ci_high, 2, True)}",
            _p(d.test.sign_p),
            _p(d.test.permutation_p),
            f"{d.test.improved}/{d.test.worsened}",
        ]
        for d in c.deltas
    ]


HEADER = ["metric", "BASE", "NEW", "NEW - BASE", "95% CI", "sign p", "perm. p", "better/worse"]


def _flip_text(f: SceneChange) -> str:
    fmt = lambda v: ("valid" if v else "invalid") if f.metric == "valid" else f"{v:g}"
    return f"{f.metric.upper()} {fmt(f.base)} -> {fmt(f.new)}"


def to_markdown(c: Comparison) -> str:
    label = definition(c.metric).label
    lines = [
        f"# {c.new_agent} ({c.new_dir}) vs {c.base_agent} ({c.base_dir})",
        "",
        f"Split {c.split}; paired over {c.shared} {c.unit}s; {label} and sub-metrics in points (x 100); bootstrap "
        f"95% intervals resample {c.unit}s ({c.resamples} resamples, seed {c.seed}).",
        "",
    ]
    lines += [f"- note: {n}" for n in c.notes] + ([""] if c.notes else [])
    if c.headline.test.mean_delta != 0.0 or c.resolution_points() > 0:
        lines += [
            f"Resolution: the {label} interval is ±{c.resolution_points():.1f} points wide at half; changes smaller than "
            f"that are not told from noise on these {c.shared} {c.unit}s.",
            "",
        ]
    if c.gate:
        lines += [f"**Regression gate: {'FAILED' if c.gate['tripped'] else 'passed'}** — {c.gate['message']}.", ""]
    lines += ["| " + " | ".join(HEADER) + " |", "|" + "---|" * len(HEADER)]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(c)]
    if len(c.by_family) > 1:
        lines += [
            "",
            f"## {label} by scene family",
            "",
            "| family | " + c.unit + "s | BASE | NEW | NEW - BASE | 95% CI |",
            "|---|---|---|---|---|---|",
        ]
        lines += [
            f"| {f['family']} | {f['units']} | {points(f['base'], 2)} | {points(f['new'], 2)} | {points(f['delta'], 2, True)} | "
            + (
                f"{points(f['ci_low'], 2, True)} .. {points(f['ci_high'], 2, True)} |"
                if math.isfinite(f["ci_low"])
                else f"(under {MIN_UNITS_FOR_CI} {c.unit}s) |"
            )
            for f in c.by_family
        ]
    worse = sum(f.new < f.base for f in c.flips)
    lines += ["", f"## Multiplier flips: {len(c.flips)} ({worse} for the worse)", ""]
    if c.flips:
        lines += ["| scene | group | role | flip |", "|---|---|---|---|"]
        lines += [f"| {f.token} | {f.group} | {f.role} | {_flip_text(f)} |" for f in c.flips[:FLIP_ROWS]]
        if len(c.flips) > FLIP_ROWS:
            lines.append(f"\n... and {len(c.flips) - FLIP_ROWS} more (see the JSON output)")
    lines += ["", f"## Scenes that changed most (scene {label})", ""]
    if c.changed:
        lines += ["| scene | group | role | BASE | NEW |", "|---|---|---|---|---|"]
        lines += [f"| {s.token} | {s.group} | {s.role} | {points(s.base, 2)} | {points(s.new, 2)} |" for s in c.changed]
    else:
        lines.append(f"No scene's {label} changed.")
    return "\n".join(lines) + "\n"


def to_junit(c: Comparison) -> str:
    """One test case, the score's regression gate (fails when it trips), with the markdown report as its output."""
    label = definition(c.metric).label
    suite = ET.Element(
        "testsuite",
        name="evalkit.analysis.compare",
        tests="1",
        failures=str(int(bool(c.gate.get("tripped")))),
        errors="0",
        skipped="0",
    )
    props = ET.SubElement(suite, "properties")
    d = c.headline.test
    for name, value in (
        ("base", c.base_dir),
        ("new", c.new_dir),
        ("split", c.split),
        ("shared_units", c.shared),
        (f"{c.metric}_delta_points", f"{100 * d.mean_delta:.4f}"),
        ("ci_low_points", f"{100 * d.ci_low:.4f}"),
        ("ci_high_points", f"{100 * d.ci_high:.4f}"),
        ("seed", c.seed),
    ):
        ET.SubElement(props, "property", name=name, value=str(value))
    name = (
        f"{label} drops by at most {c.gate['drop_points']:g} points" if c.gate else f"{label} comparison (no gate set)"
    )
    case = ET.SubElement(suite, "testcase", classname=f"evalkit.analysis.compare.{c.split}", name=name)
    if c.gate.get("tripped"):
        ET.SubElement(case, "failure", message=c.gate["message"], type=f"{label}Regression").text = c.gate["message"]
    ET.SubElement(case, "system-out").text = to_markdown(c)
    return ET.tostring(suite, encoding="unicode", xml_declaration=True) + "\n"
