"""The evaluation protocol: which scenes form a group, in which order they are scored, and how a group's scores
combine (``shared/specs/epdms.md`` §2.9 and §4).

* two-stage (navhard): a group is (original, previous, [(now_i, prev_i)...]); S_g = 1/2 [E(o) sum w_i E(now_i) +
  E(p) sum w'_i E(prev_i)] with Gaussian weights on the stage-1 planned endpoint (sigma^2 = 0.1 m^2).
* one-stage (navtest): a group is (previous, frame); the frame's EC comes from the pair; only the frame counts.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from metrics.two_stage import KERNEL_SIGMA_SQUARED_M2, followup_weights, group_score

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
    manifest = json.loads((Path(split_dir) / "manifest.json").read_text())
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


def two_stage_score(group: Group, records: dict[str, dict], sigma_squared_m2: float = KERNEL_SIGMA_SQUARED_M2) -> dict:
    """S_g and the weighted stage-2 averages of one group from its scene records (EPDMS with EC); the kernel's
    variance ``sigma_squared_m2`` [m^2] is NAVSIM's 0.1 unless a sensitivity study sets another."""
    orig, prev = records[group.id], records[group.previous]
    out = {"group": group.id}
    if not group.followups:  # stage 1 only: the mean of the two real frames
        out["score"] = 0.5 * (orig["epdms"] + prev["epdms"])
        return out
    sides = []
    for stage1, members in ((orig, [now for now, _ in group.followups]), (prev, [p for _, p in group.followups])):
        starts = np.array([records[t]["start_point"] for t in members]).reshape(len(members), 2)
        endpoint = stage1.get("endpoint")
        if endpoint is None or not np.all(np.isfinite(endpoint)):
            weights = np.full(len(members), 1.0 / max(len(members), 1))
        else:
            weights = followup_weights(np.asarray(endpoint), starts, sigma_squared_m2)
        sides.append((members, weights))
        for token, w in zip(members, weights):
            records[token]["weight"] = float(w)
    (now_members, w_now), (prev_members, w_prev) = sides
    now_scores = np.array([records[t]["epdms"] for t in now_members])
    prev_scores = np.array([records[t]["epdms"] for t in prev_members])
    out["score"] = group_score(orig["epdms"], prev["epdms"], now_scores, w_now, prev_scores, w_prev)
    out["stage_two_now"] = float(np.dot(w_now, now_scores))
    out["stage_two_prev"] = float(np.dot(w_prev, prev_scores))
    return out
