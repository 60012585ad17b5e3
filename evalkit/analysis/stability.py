"""``evalkit stability RUN...``: how fragile a leaderboard is.

Two kinds of perturbation, each compared with the nominal ranking (mean score per run, NAVSIM's settings):

* **metric settings** - every stored plan is simulated again (the same rollouts: tracker and traffic are
  deterministic) and scored under one changed knob at a time: TTC's horizon, LK's deviation threshold, EP's 5 m rule
  (:class:`evalkit.metrics.settings.MetricSettings`), the human filter off, the stage-2 kernel's variance. PDM-Closed's
  reference states and the human's rollout are kept as nominal (they are the scorer's inputs, not its knobs), and EC
  is the stored value (no knob touches it);
* **scene resampling** - a bootstrap over groups of the nominal per-group scores.

For every pair of runs: the probability that their order flips (over the metric perturbations; over the bootstrap
resamples), and for every perturbation Kendall tau-b of its ranking to the nominal one. The re-scored group scores
are kept in ``RUN/stability.json`` (keyed by :data:`STABILITY_VERSION` and the perturbation), so a second call, and
``evalkit report``, reuse them. The nominal re-scoring must reproduce the run's own scores to 1e-12, or the study
refuses the run (its results are not what this evalkit would score).
"""

from __future__ import annotations

import json
import math
import os
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from evalkit.analysis.agreement import kendall_tau_b
from evalkit.metrics.settings import NOMINAL, MetricSettings
from evalkit.results.rundir import RunDir

STABILITY_VERSION = "stability-r1"


@dataclass(frozen=True)
class Perturbation:
    label: str
    settings: MetricSettings = NOMINAL
    human_filter: bool | None = None
    sigma_squared_m2: float | None = None
    """The stage-2 kernel's variance [m^2]; None: the run's own."""

    @property
    def rescore(self) -> bool:
        """Whether the scenes must be scored again (the kernel only re-weights finished groups)."""
        return self.settings != NOMINAL or self.human_filter is not None


PERTURBATIONS = (
    Perturbation("TTC horizon 0.5 s", MetricSettings(ttc_horizon_s=0.5)),
    Perturbation("TTC horizon 1.5 s", MetricSettings(ttc_horizon_s=1.5)),
    Perturbation("LK deviation 0.3 m", MetricSettings(lk_deviation_m=0.3)),
    Perturbation("LK deviation 1.0 m", MetricSettings(lk_deviation_m=1.0)),
    Perturbation("EP rule 2.5 m", MetricSettings(ep_min_progress_m=2.5)),
    Perturbation("EP rule 10 m", MetricSettings(ep_min_progress_m=10.0)),
    Perturbation("human filter off", human_filter=False),
    Perturbation("kernel sigma^2 0.05 m^2", sigma_squared_m2=0.05),
    Perturbation("kernel sigma^2 0.5 m^2", sigma_squared_m2=0.5),
)


class StabilityError(ValueError):
    """A run the study cannot use (closed-loop, PDMS, or scores this evalkit does not reproduce); names it."""


# --- re-scoring one group -----------------------------------------------------------------------------------------
def _rescore_group(args) -> dict:
    """{label: group score} for every perturbation that re-scores, plus "nominal"."""
    from evalkit.config import RunConfig
    from evalkit.core.tracker import simulate_plan
    from evalkit.core.traffic import TrafficInput, simulate_traffic
    from evalkit.core.types import Trajectory
    from evalkit.metrics.api import REAL_ROLES, ScoringOptions, human_simulation, scene_initial_state, score_rollout
    from evalkit.metrics.context import map_layers, observation_from_traffic
    from evalkit.metrics.pdm_closed import pdm_closed
    from evalkit.results.records import GroupResult, scored_record
    from evalkit.scenarios.schema import load_scene
    from evalkit.sim.protocol import two_stage_score

    doc, group, split_dir, config, labels = args
    cfg = RunConfig(**config)
    result = GroupResult.from_json(doc)
    prepared = {}
    for rec in result.records:
        if not rec.valid or rec.plan is None:
            continue
        scene = load_scene(Path(split_dir) / f"{rec.token}.json")
        plan = np.array(rec.plan)
        state0 = scene_initial_state(scene)
        states = simulate_plan(state0, Trajectory(plan))
        frames = simulate_traffic(TrafficInput.from_scene(scene), states, cfg.traffic)
        obs = observation_from_traffic(frames, scene.traffic_lights, scene.map)
        reference = pdm_closed(state0, map_layers(scene.map, scene.ego.current_pose), obs).states
        human = {}
        if scene.identity.role in REAL_ROLES and scene.ego.future_poses is not None:
            human = dict(zip(("human_states", "human_frames"), human_simulation(scene, cfg.traffic)))
        prepared[rec.token] = (scene, plan, states, frames, reference, human)
    out = {}
    for label, settings, human_filter in labels:
        options = ScoringOptions(
            traffic=cfg.traffic,
            human_filter=cfg.human_filter if human_filter is None else human_filter,
            settings=MetricSettings(**settings),
        )
        records = {}
        for rec in result.records:
            if rec.token not in prepared:
                records[rec.token] = rec
                continue
            scene, plan, states, frames, reference, human = prepared[rec.token]
            score = score_rollout(scene, states, frames, options, reference_states=reference, **human)
            new = scored_record(scene, rec.group, plan, score, rec.exact).with_ec(rec.values.get("ec", math.nan))
            records[rec.token] = replace(new, role=rec.role, weight=rec.weight)
        if result.two_stage:
            _, summary = two_stage_score(group, records, cfg.kernel_sigma_squared_m2)
            out[label] = float(summary["score"])
        else:
            out[label] = float(records[result.scored().token].epdms)
    return out


def _cache_path(run_dir: Path) -> Path:
    return Path(run_dir) / "stability.json"


def group_scores(run_dir: Path, workers: int = 1, limit: int | None = None) -> dict:
    """{label: {group: score}} of one run under every perturbation (and "nominal"), re-scored or from its cache."""
    from evalkit.core.files import atomic_write
    from evalkit.scenarios.splits import ensure_split
    from evalkit.sim.protocol import load_groups, reweighted

    run = RunDir(run_dir)
    summary = run.summary()
    if summary.metric != "epdms":
        raise StabilityError(f"{run_dir}: a {summary.metric} run; the study perturbs EPDMS's settings")
    cfg = summary.run_config()
    if cfg.mode.value != "navsim":
        raise StabilityError(f"{run_dir}: a --mode {cfg.mode.value} run; the study re-scores NAVSIM-mode runs")
    groups = run.groups()[:limit] if limit else run.groups()
    cache_file = _cache_path(run_dir)
    key = f"{STABILITY_VERSION}|{summary.config_hash}|{len(groups)}"
    cached = json.loads(cache_file.read_text()) if cache_file.is_file() else {}
    if cached.get("key") == key:
        return cached["scores"]
    split_dir = ensure_split(cfg.split)
    protocol = {g.id: g for g in load_groups(split_dir, cfg.stages)}
    labels = [("nominal", NOMINAL.__dict__, None)] + [
        (p.label, p.settings.__dict__, p.human_filter) for p in PERTURBATIONS if p.rescore
    ]
    jobs = [(g.to_json(), protocol[g.id], str(split_dir), summary.config, labels) for g in groups]
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(_rescore_group, jobs, chunksize=4))
    else:
        results = [_rescore_group(job) for job in jobs]
    scores = {label: {g.id: r[label] for g, r in zip(groups, results)} for label, _, _ in labels}
    for g in groups:
        if abs(scores["nominal"][g.id] - g.score) > 1e-12:
            raise StabilityError(
                f"{run_dir}: group {g.id} scores {g.score!r} in the run but {scores['nominal'][g.id]!r} "
                "re-scored here (a run from another evalkit?); run it again before a stability study"
            )
    for p in PERTURBATIONS:
        if p.sigma_squared_m2 is not None:
            scores[p.label] = {
                g.id: (reweighted(g, protocol[g.id], p.sigma_squared_m2).score if g.two_stage else g.score)
                for g in groups
            }
    atomic_write(cache_file, json.dumps({"key": key, "scores": scores}).encode())
    return scores


# --- the study ------------------------------------------------------------------------------------------------------
def stability(
    run_dirs: list[Path], workers: int | None = None, seed: int = 0, resamples: int = 1000, limit: int | None = None
) -> dict:
    workers = workers or min(2, os.cpu_count() or 1)
    names = [RunDir(d).summary().agent for d in run_dirs]
    names = [n if names.count(n) == 1 else f"{n} ({Path(d).name})" for n, d in zip(names, run_dirs)]
    per_run = [group_scores(Path(d), workers, limit) for d in run_dirs]
    common = sorted(set.intersection(*(set(s["nominal"]) for s in per_run)))
    if not common:
        raise StabilityError("the runs share no group")
    matrix = {label: np.array([[s[label][g] for g in common] for s in per_run]) for label in per_run[0]}
    nominal = matrix["nominal"].mean(axis=1)
    pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))]
    sign = lambda m: np.sign(m[:, None] - m[None, :])
    out = {
        "version": STABILITY_VERSION,
        "runs": names,
        "groups": len(common),
        "seed": seed,
        "resamples": resamples,
        "nominal": dict(zip(names, nominal.tolist())),
        "perturbations": {},
    }
    flips = np.zeros((len(names), len(names)))
    for p in PERTURBATIONS:
        means = matrix[p.label].mean(axis=1)
        flipped = sign(means) != sign(nominal)
        flips += flipped
        out["perturbations"][p.label] = {
            "means": dict(zip(names, means.tolist())),
            "kendall_tau": kendall_tau_b(nominal, means),
            "flipped_pairs": [[names[i], names[j]] for i, j in pairs if flipped[i, j]],
        }
    rng = np.random.default_rng(seed)
    n = len(common)
    boot_flips, taus = np.zeros((len(names), len(names))), []
    for _ in range(resamples):
        means = matrix["nominal"][:, rng.integers(0, n, n)].mean(axis=1)
        boot_flips += sign(means) != sign(nominal)
        taus.append(kendall_tau_b(nominal, means))
    taus = np.array(taus)
    out["bootstrap"] = {
        "kendall_tau_mean": float(np.nanmean(taus)),
        "kendall_tau_p5": float(np.nanpercentile(taus, 5)),
        "rankings_unchanged": float(np.mean(taus == 1.0)),
    }
    out["pairs"] = [
        {
            "a": names[i],
            "b": names[j],
            "delta": float(nominal[i] - nominal[j]),
            "p_flip_metric": float(flips[i, j] / len(PERTURBATIONS)),
            "p_flip_bootstrap": float(boot_flips[i, j] / resamples),
        }
        for i, j in pairs
    ]
    return out


def to_markdown(study: dict) -> str:
    order = sorted(study["nominal"], key=lambda n: -study["nominal"][n])
    lines = [
        f"Ranking stability of {len(order)} runs over {study['groups']} groups ({study['resamples']} bootstrap resamples)",
        "",
        "| perturbation | " + " | ".join(order) + " | Kendall tau | flipped pairs |",
        "|---|" + "---|" * (len(order) + 2),
        "| nominal | " + " | ".join(f"{100 * study['nominal'][n]:.1f}" for n in order) + " | 1.00 | - |",
    ]
    for label, p in study["perturbations"].items():
        flipped = ", ".join(f"{a} / {b}" for a, b in p["flipped_pairs"]) or "-"
        lines.append(
            f"| {label} | "
            + " | ".join(f"{100 * p['means'][n]:.1f}" for n in order)
            + f" | {p['kendall_tau']:.2f} | {flipped} |"
        )
    b = study["bootstrap"]
    lines += [
        "",
        f"Bootstrap over groups: Kendall tau to the nominal ranking mean {b['kendall_tau_mean']:.2f}, 5th percentile "
        f"{b['kendall_tau_p5']:.2f}; the ranking is unchanged in {100 * b['rankings_unchanged']:.0f} % of resamples.",
        "",
        "| pair | delta [points] | P(flip), metric settings | P(flip), scene resampling |",
        "|---|---|---|---|",
    ]
    for pr in sorted(study["pairs"], key=lambda p: -p["p_flip_bootstrap"]):
        lines.append(
            f"| {pr['a']} / {pr['b']} | {100 * pr['delta']:+.1f} | {pr['p_flip_metric']:.2f} | {pr['p_flip_bootstrap']:.2f} |"
        )
    return "\n".join(lines) + "\n"
