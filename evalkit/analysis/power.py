"""How many groups and retrained seeds an ablation needs to tell two variants apart (``evalkit power``).

The model of a checkpoint c (variant v, training seed s) scoring group g: ``y = mu_v + b_c + e_cg`` with ``b_c`` the
retraining offset (SD ``sigma_seed``: a checkpoint's mean over infinitely many groups moves by it when the same
variant is trained again) and ``e_cg`` the group-level noise, whose paired difference between two checkpoints on the
same group has SD ``sigma_pair``. Comparing variants A and B by the mean over S seeds each, every seed on the same
G groups::

    Var(delta) = 2 sigma_seed^2 / S + sigma_pair^2 / (G S)

and the smallest difference found with probability ``power`` by a two-sided test at ``alpha`` is
``(z_{1-alpha/2} + z_{power}) sqrt(Var)``. Both SDs come from runs: ``sigma_pair`` from the per-group differences of
any two checkpoints on the same groups, ``sigma_seed`` from pairs of retrains of one variant (the squared mean
difference of a pair estimates ``2 sigma_seed^2 + sigma_pair^2 / G``), or from such differences recorded elsewhere.
More groups shrink only the second term; only more seeds shrink the first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from statistics import NormalDist

import numpy as np

from evalkit.results.rundir import RunDir


class PowerError(ValueError):
    pass


@dataclass(frozen=True)
class RetrainDelta:
    """The mean EPDMS difference [points] between two trainings of one variant over ``groups`` shared groups."""

    delta: float
    groups: int
    source: str


def paired_group_deltas(a: Path, b: Path) -> np.ndarray:
    """Per-group score differences B - A [EPDMS points] over the groups both runs scored (NaN groups dropped)."""
    ga = {g.id: g.score for g in RunDir(a).groups()}
    gb = {g.id: g.score for g in RunDir(b).groups()}
    shared = sorted(set(ga) & set(gb))
    if not shared:
        raise PowerError(f"{a} and {b} share no scored group")
    d = 100.0 * np.array([gb[k] - ga[k] for k in shared], dtype=float)
    return d[np.isfinite(d)]


def retrain_pairs_from_sweep(sweep_dir: Path, seed_axis: str = "agent_params.seed") -> list[tuple[Path, Path]]:
    """Every pair of finished cells of ``sweep_dir`` (an ``evalkit sweep`` output) that differ only in ``seed_axis``:
    the retrains of each variant. Unbiased together: each pair's squared mean difference has the same expectation."""
    import json

    record_path = Path(sweep_dir) / "sweep.json"
    try:
        record = json.loads(record_path.read_text())
        cells = [c for c in record["cells"] if c.get("status") == "done"]
        by_rest: dict[str, list[str]] = {}
        for c in cells:
            if seed_axis in c["params"]:
                rest = json.dumps({k: v for k, v in c["params"].items() if k != seed_axis}, sort_keys=True)
                by_rest.setdefault(rest, []).append(c["name"])
    except (OSError, json.JSONDecodeError, KeyError, TypeError, AttributeError) as exc:
        raise PowerError(f"{record_path}: not a finished sweep's record ({exc})") from None
    cells_dir = Path(sweep_dir) / "cells"
    pairs = [
        (cells_dir / names[i], cells_dir / names[j])
        for names in by_rest.values()
        for i in range(len(names))
        for j in range(i + 1, len(names))
    ]
    if not pairs:
        raise PowerError(f"{sweep_dir}: no two finished cells differ only in {seed_axis}")
    return pairs


def estimate(
    pairs: list[tuple[Path, Path]],
    retrains: list[tuple[Path, Path]],
    deltas: list[RetrainDelta],
    sigma_seed: float | None = None,
) -> dict:
    """sigma_pair [points] pooled over every pair of runs (``pairs`` and ``retrains``), sigma_seed [points] from the
    retrain pairs and recorded deltas, or ``sigma_seed`` as given (then marked ``assumed``). Each input's numbers are
    in the result, so the estimate can be checked."""
    rows, pooled = [], []
    for kind, items in (("pair", pairs), ("retrain", retrains)):
        for a, b in items:
            d = paired_group_deltas(Path(a), Path(b))
            if len(d) < 2:
                raise PowerError(f"{a} and {b}: {len(d)} shared groups; at least 2 are needed for a spread")
            pooled.append((len(d) - 1, float(np.var(d, ddof=1))))
            rows.append(
                {
                    "kind": kind,
                    "a": str(a),
                    "b": str(b),
                    "groups": len(d),
                    "mean_delta": float(d.mean()),
                    "sd_per_group": float(np.std(d, ddof=1)),
                }
            )
    if not pooled:
        raise PowerError("no pair of runs to measure the per-group spread from (pass --pair A B or --retrain A B)")
    sigma_pair = math.sqrt(sum(df * v for df, v in pooled) / sum(df for df, _ in pooled))
    seed_terms = [(r["mean_delta"], r["groups"], f"{r['a']} vs {r['b']}") for r in rows if r["kind"] == "retrain"]
    seed_terms += [(d.delta, d.groups, d.source) for d in deltas]
    if sigma_seed is not None:
        return {
            "sigma_pair": sigma_pair,
            "sigma_seed": float(sigma_seed),
            "sigma_seed_assumed": True,
            "runs": rows,
            "retrain_deltas": [{"delta": m, "groups": g, "source": s} for m, g, s in seed_terms],
        }
    if not seed_terms:
        raise PowerError(
            "no retraining difference to measure sigma_seed from (pass --retrain A B or --retrain-delta D@G)"
        )
    # E[m^2] = 2 sigma_seed^2 + sigma_pair^2 / G, averaged over the retrain differences
    parts = [(m * m - sigma_pair**2 / g) / 2.0 for m, g, _ in seed_terms]
    sigma_seed = math.sqrt(max(0.0, float(np.mean(parts))))
    return {
        "sigma_pair": sigma_pair,
        "sigma_seed": sigma_seed,
        "sigma_seed_assumed": False,
        "runs": rows,
        "retrain_deltas": [{"delta": m, "groups": g, "source": s} for m, g, s in seed_terms],
    }


def detectable(
    sigma_pair: float, sigma_seed: float, groups: int, seeds: int, alpha: float = 0.05, power: float = 0.8
) -> float:
    """The smallest true difference [points] between two variants that S seeds each on G shared groups detect with
    probability ``power`` at two-sided level ``alpha``."""
    z = NormalDist().inv_cdf(1 - alpha / 2) + NormalDist().inv_cdf(power)
    return z * math.sqrt(2 * sigma_seed**2 / seeds + sigma_pair**2 / (groups * seeds))


def power_table(
    est: dict, groups: list[int], seeds: list[int], effect: float, alpha: float = 0.05, power: float = 0.8
) -> dict:
    cells = {
        (g, s): detectable(est["sigma_pair"], est["sigma_seed"], g, s, alpha, power) for g in groups for s in seeds
    }
    enough = sorted((g * s, s, g) for (g, s), v in cells.items() if v <= effect)
    return {
        "effect": effect,
        "alpha": alpha,
        "power": power,
        "groups": groups,
        "seeds": seeds,
        "detectable": {f"{g}x{s}": v for (g, s), v in cells.items()},
        "cheapest": None if not enough else {"groups": enough[0][2], "seeds": enough[0][1]},
    }


def to_markdown(est: dict, table: dict) -> str:
    seed = f"{est['sigma_seed']:.2f} points" + (" (assumed)" if est.get("sigma_seed_assumed") else "")
    lines = [f"sigma_pair (per-group paired SD) {est['sigma_pair']:.1f} points; sigma_seed (retraining) {seed}", ""]
    for r in est["runs"]:
        lines.append(
            f"- {r['kind']}: {r['b']} - {r['a']}: {r['mean_delta']:+.2f} over {r['groups']} groups "
            f"(per-group SD {r['sd_per_group']:.1f})"
        )
    for r in est["retrain_deltas"]:
        if not any(f"{x['a']} vs {x['b']}" == r["source"] for x in est["runs"]):
            lines.append(f"- retrain difference {r['delta']:+.2f} over {r['groups']} groups ({r['source']})")
    lines += [
        "",
        f"Smallest difference detected (two-sided alpha {table['alpha']}, power {table['power']}), points:",
        "",
        "| groups | " + " | ".join(f"{s} seed{'s' if s > 1 else ''}" for s in table["seeds"]) + " |",
        "|---:|" + "---:|" * len(table["seeds"]),
    ]
    for g in table["groups"]:
        lines.append(f"| {g} | " + " | ".join(f"{table['detectable'][f'{g}x{s}']:.1f}" for s in table["seeds"]) + " |")
    c = table["cheapest"]
    lines += [
        "",
        f"A {table['effect']:g}-point difference needs "
        + (
            f"{c['seeds']} seeds x {c['groups']} groups (the fewest checkpoint-group evaluations in the table)."
            if c
            else "more than the table holds: more seeds (the retraining term does not shrink with groups)."
        ),
    ]
    return "\n".join(lines) + "\n"
