"""The evaluation protocol: which scenes form a group, in which order they are scored, and how a group's scores
combine (``docs/spec.md`` §2.9 and §4).

* two-stage (navhard): a group is (original, previous, [(now_i, prev_i)...]); S_g = 1/2 [E(o) sum w_i E(now_i) +
  E(p) sum w'_i E(prev_i)] with Gaussian weights on the stage-1 planned endpoint (sigma^2 = 0.1 m^2).
* one-stage (navtest): a group is (previous, frame); the frame's EC comes from the pair; only the frame counts.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from evalkit.metrics.comfort import extended_comfort
from evalkit.metrics.two_stage import KERNEL_SIGMA_SQUARED_M2, followup_weights, group_score
from evalkit.results.records import GroupResult, SceneRecord
from evalkit.scenarios.splits import read_manifest

EC_OFFSET_S = 0.5


@dataclass(frozen=True)
class Group:
    id: str
    """The token of the scene the group is named after (the original / the scored frame)."""
    order: tuple[str, ...]
    """Scenes in scoring order."""
    ec_pairs: tuple[tuple[str, str], ...]
    """(scene, the scene 0.5 s earlier): both members get the same EC (two-stage); one-stage: the first only."""
    kind: str
    followups: tuple[tuple[str, str], ...] = ()
    previous: str | None = None


def load_groups(split_dir: Path, stages: int) -> list[Group]:
    """Groups of a generated split, in manifest order. ``stages`` = 1 on a two-stage split scores stage 1 only."""
    manifest = read_manifest(Path(split_dir))
    kind = manifest["config"]["kind"]
    groups = []
    for row in manifest["scenes"]:
        if kind == "two_stage" and row["role"] == "original":
            pairs = tuple(tuple(p) for p in row["followups"]) if stages == 2 else ()
            order = (row["token"], row["previous_token"]) + tuple(t for pair in pairs for t in pair)
            ec = ((row["token"], row["previous_token"]),) + pairs
            groups.append(Group(row["token"], order, ec, "two_stage", pairs, row["previous_token"]))
        elif kind in ("one_stage", "train") and row["role"] == "single":
            prev = row.get("previous_token")
            order = ((prev,) if prev else ()) + (row["token"],)
            groups.append(Group(row["token"], order, ((row["token"], prev),) if prev else (), "one_stage", (), prev))
    return groups


def stage_two_weights(
    group: Group, records: Mapping[str, SceneRecord], sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2
) -> dict[str, float]:
    """Kernel weight of every follow-up from its side's stage-1 planned endpoint (uniform when that plan was invalid:
    there is no endpoint to weigh by), each side normalised to sum 1 (spec §4.4). A follow-up whose scene file
    could not be read has no start point: it gets weight 0 and the others share the side (all of them uniform
    when none has one)."""
    weights = {}
    for stage1, members in (
        (group.id, [now for now, _ in group.followups]),
        (group.previous, [p for _, p in group.followups]),
    ):
        starts = np.array([records[t].start_point for t in members], dtype=np.float64).reshape(len(members), 2)
        known = np.all(np.isfinite(starts), axis=1)
        if not np.any(known):
            known[:] = True
        endpoint = records[stage1].endpoint
        w = np.zeros(len(members))
        if endpoint is None or not np.all(np.isfinite(endpoint)):
            w[known] = 1.0 / max(int(known.sum()), 1)
        else:
            w[known] = followup_weights(np.asarray(endpoint), starts[known], sigma_squared_m2)
        weights.update({t: float(v) for t, v in zip(members, w)})
    return weights


def two_stage_score(
    group: Group, records: Mapping[str, SceneRecord], sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2
) -> tuple[dict[str, SceneRecord], dict]:
    """The records with their stage-2 weights, and S_g with the weighted stage-2 averages of one group (EPDMS with
    EC); the kernel's variance ``sigma_squared_m2`` [m^2] is NAVSIM's 0.1 unless a sensitivity study sets another."""
    orig, prev = records[group.id], records[group.previous]
    if not group.followups:  # stage 1 only: the mean of the two real frames
        return dict(records), {"score": 0.5 * (orig.epdms + prev.epdms)}
    weights = stage_two_weights(group, records, sigma_squared_m2)
    records = {t: replace(r, weight=weights[t]) if t in weights else r for t, r in records.items()}
    now_members, prev_members = [n for n, _ in group.followups], [p for _, p in group.followups]
    w_now, w_prev = np.array([weights[t] for t in now_members]), np.array([weights[t] for t in prev_members])
    now_scores = np.array([records[t].epdms for t in now_members])
    prev_scores = np.array([records[t].epdms for t in prev_members])
    score = group_score(orig.epdms, prev.epdms, now_scores, w_now, prev_scores, w_prev)
    return records, {
        "score": score,
        "stage_two_now": float(np.dot(w_now, now_scores)),
        "stage_two_prev": float(np.dot(w_prev, prev_scores)),
    }


def exact_tokens(group: Group) -> tuple[str, str]:
    """The exact-mode follow-ups' tokens (``evalkit.scenarios.exact``): from where the original's and previous' plans went."""
    return f"{group.id}-exact-now", f"{group.id}-exact-prev"


def complete_group(
    group: Group,
    records: Mapping[str, SceneRecord],
    states: Mapping[str, np.ndarray],
    order: Sequence[str],
    sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2,
    exact: bool = False,
) -> GroupResult:
    """The group's result from its scored scenes: EC (EPDMS only) of every pair from the two rollouts (``states``: token ->
    (41, StateIndex) ego states, missing for an invalid plan, whose partner then gets no EC either), EPDMS
    recomputed with EC, stage-2 weights and S_g (two-stage) or the frame's EPDMS (one-stage); with ``exact``, also
    S_g with stage 2 scored from the exact-mode follow-ups (0 where the stage-1 plan was invalid)."""
    records = dict(records)
    exact_now, exact_prev = exact_tokens(group)
    pairs = list(group.ec_pairs) + ([(exact_now, exact_prev)] if exact_now in records else [])
    if any("ec" not in r.definition.names for r in records.values()):
        pairs = []  # PDMS has no EC
    for current, previous in pairs:
        a, b = states.get(current), states.get(previous)
        if a is not None and b is not None:
            result = extended_comfort(a, b, EC_OFFSET_S)
            ec, detail = result.value, f"pair {current} / {previous}: {result.detail}"
        else:
            ec, detail = math.nan, f"pair {current} / {previous}: a plan is missing"
        for token in (current, previous) if group.kind == "two_stage" else (current,):
            records[token] = records[token].with_ec(ec, detail)
    if group.kind == "two_stage":
        records, summary = two_stage_score(group, records, sigma_squared_m2)
    else:
        summary = {"score": records[group.id].epdms}
    if exact:
        now_e = records[exact_now].epdms if exact_now in records else 0.0
        prev_e = records[exact_prev].epdms if exact_prev in records else 0.0
        summary["score_exact"] = group_score(
            records[group.id].epdms,
            records[group.previous].epdms,
            np.array([now_e]),
            np.ones(1),
            np.array([prev_e]),
            np.ones(1),
        )
    return GroupResult(group.id, group.kind, tuple(records[t] for t in order), **summary)


def reweighted(result: GroupResult, group: Group, sigma_squared_m2: float) -> GroupResult:
    """A finished group scored again with another stage-2 kernel variance: only weights and S_g change."""
    records, summary = two_stage_score(group, {r.token: r for r in result.records}, sigma_squared_m2)
    return replace(result, records=tuple(records[r.token] for r in result.records), **summary)
