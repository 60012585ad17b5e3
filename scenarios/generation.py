"""Generating a built-in split: log i gets the family ``FAMILY_ORDER[i % 10]``, difficulty
``DIFFICULTIES[(i + i // 10) % 3]`` and a seed derived from the split's base seed; logs are spread over worker
processes and the manifest is written last (:mod:`scenarios.splits` finds and reads what this writes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from evalkit.core.constants import SIM_DT_S
from evalkit.core.files import atomic_write
from evalkit.core.highway.export import export_map, export_tracks
from evalkit.core.highway.world import run_world
from evalkit.core.scene import Scene, SceneIdentity, SceneRole
from scenarios.cutting import crop_map, cut_lights, cut_scene, driving_command, make_token
from scenarios.followups import NOW_STEP, PREV_STEP, expert_future, perturb_plan, plan_grid, rollout_followup, synthetic_parts, usable_start
from scenarios.generators.families import DIFFICULTIES, FAMILIES
from scenarios.schema import FORMAT_VERSION, save_scene
from scenarios.splits import GENERATOR_VERSION, MANIFEST, SplitConfig

FAMILY_ORDER = tuple(FAMILIES)
FIRST_T0_S = 4.0


def _log_seed(cfg: SplitConfig, index: int) -> int:
    return int.from_bytes(hashlib.sha256(f"{cfg.base_seed}:{cfg.name}:{index}".encode()).digest()[:4], "little")


def _identity(cfg, log_id, family, difficulty, role, t_s, token, tags, **links) -> SceneIdentity:
    return SceneIdentity(token=token, log_id=log_id, timestamp_us=int(round(t_s * 1e6)), family=family,
                         difficulty=difficulty, split=cfg.name, role=role, tags=tags, **links)


def _scene_times(cfg: SplitConfig) -> list[float]:
    if cfg.kind == "two_stage":
        return [FIRST_T0_S]
    return [FIRST_T0_S + 6.0 * j for j in range(cfg.scenes_per_log)]


def generate_log(cfg: SplitConfig, index: int, out_dir: Path) -> list[dict]:
    """Generate the scenes of log ``index`` into ``out_dir``; returns their manifest rows."""
    family = FAMILY_ORDER[index % len(FAMILY_ORDER)]
    difficulty = DIFFICULTIES[(index + index // len(FAMILY_ORDER)) % len(DIFFICULTIES)]
    seed = _log_seed(cfg, index)
    rng = np.random.default_rng(seed)
    spec = FAMILIES[family](rng, difficulty, FIRST_T0_S)
    times = _scene_times(cfg)
    duration = times[-1] + (8.0 if cfg.kind == "two_stage" else 4.0) + 0.05
    log = run_world(spec, duration, seed)
    tracks = export_tracks(log)
    full_map = export_map(spec)
    log_id = f"{cfg.name}-{index:05d}-{family}"
    tags = tuple(spec.tags) + (("human_crashed",) if tracks.ego_crashed.any() else ())
    extras = {"generator": GENERATOR_VERSION, "seed": seed, "log_index": index}
    scenes: list[Scene] = []

    def real(t_s, role, **links):
        k = int(round(t_s / SIM_DT_S))
        token = make_token(cfg.name, seed, index, "real", k)
        return cut_scene(spec, tracks, full_map, k, _identity(cfg, log_id, family, difficulty, role, t_s, token, tags, **links), extras)

    for t_s in times:
        if cfg.kind == "train":
            scenes.append(real(t_s, SceneRole.SINGLE))
        elif cfg.kind == "one_stage":
            k = int(round(t_s / SIM_DT_S))
            cur_token = make_token(cfg.name, seed, index, "real", k)
            prev_token = make_token(cfg.name, seed, index, "real", k - 5)
            scenes.append(real(t_s, SceneRole.SINGLE, previous_token=prev_token))
            scenes.append(real(t_s - 0.5, SceneRole.PREVIOUS, original_token=cur_token))
        else:
            scenes.extend(_two_stage_group(cfg, spec, tracks, full_map, seed, index, t_s, log_id, family, difficulty, tags, extras, rng))
    rows = []
    for scene in scenes:
        save_scene(scene, out_dir)
        ident = scene.identity
        rows.append({
            "token": ident.token, "role": ident.role.value, "family": family, "difficulty": difficulty,
            "log_id": log_id, "timestamp_us": ident.timestamp_us, "original_token": ident.original_token,
            "previous_token": ident.previous_token, "followups": [list(p) for p in ident.followup_tokens],
            "command": scene.ego.driving_command.value, "num_agents": scene.agents.num_agents, "tags": list(ident.tags),
        })
    return rows


def _two_stage_group(cfg, spec, tracks, full_map, seed, index, t_s, log_id, family, difficulty, tags, extras, rng) -> list[Scene]:
    k0 = int(round(t_s / SIM_DT_S))
    orig_token = make_token(cfg.name, seed, index, "real", k0)
    prev_token = make_token(cfg.name, seed, index, "real", k0 - 5)
    count = int(rng.integers(cfg.followups[0], cfg.followups[1] + 1))
    base = cut_scene(spec, tracks, full_map, k0, _identity(cfg, log_id, family, difficulty, SceneRole.ORIGINAL, t_s, orig_token, tags), extras)
    pairs, synthetic = [], []
    candidates = []
    for lateral, factor in plan_grid(rng):
        if len(candidates) == count:
            break
        plan = perturb_plan(base.ego.future_poses, lateral, factor)
        ego81, frames = rollout_followup(tracks, full_map, k0, plan)
        if usable_start(full_map, ego81):
            candidates.append((lateral, factor, ego81, frames))
    for j, (lateral, factor, ego81, frames) in enumerate(candidates):
        now_tok = make_token(cfg.name, seed, index, "syn", k0, j, "now", synthetic=True)
        prev_tok = make_token(cfg.name, seed, index, "syn", k0, j, "prev", synthetic=True)
        pairs.append((now_tok, prev_tok))
        for step, token, role, link in ((NOW_STEP, now_tok, SceneRole.SYNTHETIC_NOW, prev_tok), (PREV_STEP, prev_tok, SceneRole.SYNTHETIC_PREV, None)):
            ego, agents, xy = synthetic_parts(ego81, frames, step, expert_future(tracks, k0, step))
            ego = dataclasses.replace(ego, driving_command=driving_command(spec, full_map, xy))
            scene_map = crop_map(full_map, xy)
            ident = _identity(cfg, log_id, family, difficulty, role, t_s + step * SIM_DT_S, token, tags,
                              original_token=orig_token, previous_token=link)
            synthetic.append(Scene(ident, scene_map, cut_lights(tracks, k0 + step, scene_map), agents, ego,
                                   dict(extras, plan_lateral_offset_m=lateral, plan_speed_factor=factor)))
    original = dataclasses.replace(base, identity=dataclasses.replace(base.identity, previous_token=prev_token, followup_tokens=tuple(pairs)))
    previous = cut_scene(spec, tracks, full_map, k0 - 5, _identity(cfg, log_id, family, difficulty, SceneRole.PREVIOUS, t_s - 0.5, prev_token, tags, original_token=orig_token), extras)
    return [original, previous] + synthetic


class GenerationError(RuntimeError):
    """A log of a built-in split could not be generated; names the split, log, family and seed."""


def _generate_one(args):
    cfg, index, out_dir = args
    out = Path(out_dir)
    done = out / ".logs" / f"{index:05d}.json"
    if done.is_file():  # finished by an earlier, interrupted call
        return index, json.loads(done.read_text())
    try:
        rows = generate_log(cfg, index, out)
    except Exception as exc:
        family = FAMILY_ORDER[index % len(FAMILY_ORDER)]
        raise GenerationError(f"split {cfg.name}: log {index} ({family}, seed {_log_seed(cfg, index)}) failed: {exc!r}") from exc
    done.parent.mkdir(exist_ok=True)
    atomic_write(done, json.dumps(rows).encode())
    return index, rows


def generate_split(cfg: SplitConfig, out: Path, workers: int | None = None, progress=None) -> None:
    """Generate every log of ``cfg`` into ``out`` (resuming from the finished logs' markers), then its manifest."""
    out.mkdir(parents=True, exist_ok=True)
    workers = workers or min(2, os.cpu_count() or 1)
    jobs = [(cfg, i, str(out)) for i in range(cfg.num_logs)]
    results: dict[int, list[dict]] = {}
    if workers > 1:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for index, rows in pool.map(_generate_one, jobs):
                results[index] = rows
                if progress:
                    progress(len(results), cfg.num_logs)
    else:
        for job in jobs:
            index, rows = _generate_one(job)
            results[index] = rows
            if progress:
                progress(len(results), cfg.num_logs)
    doc = {
        "split": cfg.name, "config": dataclasses.asdict(cfg), "config_hash": cfg.config_hash(),
        "generator_version": GENERATOR_VERSION, "format_version": FORMAT_VERSION,
        "scenes": [row for i in sorted(results) for row in results[i]],
    }
    atomic_write(out / MANIFEST, (json.dumps(doc, indent=1) + "\n").encode())


