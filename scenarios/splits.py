"""Built-in splits: their configurations, where they are cached, their manifests (generated on first use by
:mod:`evalkit.scenarios.generation`, which this module imports only then: finding a cached split imports no simulator).

Each split is a list of logs generated deterministically from pinned seeds, so regenerating gives byte-identical
files whatever the number of worker processes. The cache lives in ``$EVALKIT_CACHE`` (default
``~/.cache/evalkit``) under ``scenarios/<split>-<config hash>/``; ``manifest.json`` is written last, so a split whose
manifest exists is complete and a second call is instant.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from evalkit.core.paths import cache_root
from evalkit.scenarios.schema import FORMAT_VERSION

GENERATOR_VERSION = "gen-7"


@dataclass(frozen=True)
class SplitConfig:
    name: str
    kind: str
    """``train`` (single frames), ``one_stage`` (frames + their t - 0.5 s predecessors) or ``two_stage``."""
    num_logs: int
    base_seed: int
    scenes_per_log: int = 1
    followups: tuple[int, int] = (5, 20)
    """Two-stage: the number of follow-up pairs per group is drawn from this closed range."""
    curated: bool = True
    """False: the generator's raw frames, without :mod:`evalkit.scenarios.curation` (to see what curation does)."""

    def recipe(self):
        from evalkit.scenarios.curation import RECIPE, UNCURATED

        return RECIPE if self.curated else UNCURATED

    def config_hash(self) -> str:
        blob = json.dumps(
            [dataclasses.asdict(self), GENERATOR_VERSION, FORMAT_VERSION, self.recipe().to_dict()], sort_keys=True
        )
        return hashlib.sha256(blob.encode()).hexdigest()[:10]


SPLITS: dict[str, SplitConfig] = {
    "navtrain": SplitConfig("navtrain", "train", num_logs=200, base_seed=1000, scenes_per_log=3),
    "navtest": SplitConfig("navtest", "one_stage", num_logs=500, base_seed=2000, scenes_per_log=2),
    # NAVSIM's navhard_two_stage: 225 groups, i.e. 450 stage-1 scenes (an original and its previous frame each)
    # and 5,462 stage-2 scenes (5 to 20 follow-up pairs per group); docs/spec.md 4.1
    "navhard": SplitConfig("navhard", "two_stage", num_logs=225, base_seed=3000),
    "navhard-mid": SplitConfig("navhard-mid", "two_stage", num_logs=100, base_seed=6000),
    "navtest-mini": SplitConfig("navtest-mini", "one_stage", num_logs=20, base_seed=4000),
    "navhard-mini": SplitConfig("navhard-mini", "two_stage", num_logs=10, base_seed=5000, followups=(5, 5)),
}


def split_config(name: str, num_logs: int | None = None, curated: bool = True) -> SplitConfig:
    if name not in SPLITS:
        from evalkit.scenarios.imported import imported_names

        users = imported_names()
        raise ValueError(
            f"unknown split {name!r}; built-in splits: {', '.join(SPLITS)}"
            + (f"; imported: {', '.join(users)}" if users else "")
        )
    cfg = SPLITS[name]
    if num_logs is not None:
        cfg = dataclasses.replace(cfg, num_logs=int(num_logs))
    return cfg if curated else dataclasses.replace(cfg, curated=False)


def split_version(name: str) -> str:
    """What a split's scenes are: a built-in split's name and config hash (generator, recipe, format versions and
    sizes are in it), an imported one's name and the hash of its sources and converter. Runs record it, so a run
    scored on an older generation of the split is never resumed, reused or compared as if it were of the current one."""
    imported = _imported(name)
    if imported is not None:
        return imported["split_version"]
    return f"{name}-{split_config(name).config_hash()}"


def traffic_rules_version(name: str) -> str | None:
    """The rules a split's recorded traffic follows when simulated (``RECORDED_RULES_VERSION``) for an imported split
    of recorded logs; None for a built-in split, whose traffic is NAVSIM's IDM. Runs record it beside the split
    version: a run under older rules is not the current one, though its scenes are."""
    if _imported(name) is None:
        return None
    from evalkit.core.traffic import RECORDED_RULES_VERSION

    return RECORDED_RULES_VERSION


def scored_on(name: str) -> str:
    """What a run on split ``name`` is scored on, in words: its split version, and its traffic rules where recorded."""
    return describe_scoring(split_version(name), traffic_rules_version(name))


def describe_scoring(split_version_text: str, rules: str | None) -> str:
    """A split version and traffic rules in the words :func:`scored_on` and a stale run's message use."""
    return split_version_text + (f" with {rules} traffic" if rules else "")


def _imported(name: str) -> dict | None:
    if name in SPLITS:
        return None
    from evalkit.scenarios.imported import imported_split

    return imported_split(name)


def split_dir(cfg: SplitConfig) -> Path:
    return cache_root() / "scenarios" / f"{cfg.name}{'' if cfg.curated else '-uncurated'}-{cfg.config_hash()}"


def ensure_split(
    name: str,
    num_logs: int | None = None,
    workers: int | None = None,
    progress=None,
    curated: bool = True,
    remote=None,
) -> Path:
    """The directory of a built-in split, generating it first if it is not cached; returns its path (``remote``: see
    :func:`~evalkit.scenarios.generation.generate_split`).

    Each finished log leaves a marker in ``.logs/``, so an interrupted generation resumes where it stopped. An
    imported split (:mod:`evalkit.scenarios.imported`) is returned as it is."""
    imported = _imported(name)
    if imported is not None:
        return imported["directory"]
    cfg = split_config(name, num_logs, curated)
    out = split_dir(cfg)
    if (out / MANIFEST).is_file():
        return out
    import fcntl

    from evalkit.scenarios.generation import generate_split

    out.parent.mkdir(parents=True, exist_ok=True)
    # one generator per split at a time (two runs, or test workers, starting on a cold cache): the others wait for
    # its manifest instead of writing the same files; the lock file stays (unlinking a held lock races)
    with open(out.parent / f".{out.name}.lock", "a+") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (out / MANIFEST).is_file():
            seed_from_smaller(cfg, out)
            generate_split(cfg, out, workers, progress, remote)
    return out


def seed_from_smaller(cfg: SplitConfig, out: Path) -> int:
    """Link into ``out`` the finished logs of a cached, smaller generation of the same split (same config but
    ``num_logs``, same generator, format and recipe): slot i does not depend on the split's size (the family schedule
    is a prefix code, seeds and tokens are per slot), so a 1,000-log navtrain starts from the 200-log one's 200 logs
    instead of simulating them again. Returns the number of logs linked (the generator skips them by their markers)."""
    mine = dataclasses.asdict(cfg)
    best: tuple[int, Path] | None = None
    for other in out.parent.glob(f"{out.name.rsplit('-', 1)[0]}-*"):
        if other == out or not (other / MANIFEST).is_file():
            continue
        try:
            doc = json.loads((other / MANIFEST).read_text())
        except (OSError, json.JSONDecodeError):
            continue
        theirs = doc.get("config", {})
        n = theirs.get("num_logs")
        same = (
            _without_size(theirs) == _without_size(mine)
            and doc.get("generator_version") == GENERATOR_VERSION
            and doc.get("format_version") == FORMAT_VERSION
            and doc.get("curation") == json.loads(json.dumps(cfg.recipe().to_dict()))
        )
        if same and isinstance(n, int) and n < cfg.num_logs and (best is None or n > best[0]):
            best = (n, other)
    if best is None:
        return 0
    linked = 0
    (out / ".logs").mkdir(parents=True, exist_ok=True)
    for marker in sorted((best[1] / ".logs").glob("*.json")):
        if (out / ".logs" / marker.name).is_file():
            continue
        for row in json.loads(marker.read_text()):
            for f in best[1].glob(f"{row['token']}.*"):
                _link(f, out / f.name)
        _link(marker, out / ".logs" / marker.name)  # the marker last: a log counts as done once its files are there
        linked += 1
    return linked


def _without_size(config: dict) -> dict:
    """A split config as JSON holds it (tuples as lists), less its number of logs."""
    return json.loads(json.dumps({k: v for k, v in config.items() if k != "num_logs"}))


def _link(src: Path, dst: Path) -> None:
    import os
    import shutil

    if dst.exists():
        return
    try:
        os.link(src, dst)
    except OSError:  # another file system
        shutil.copy2(src, dst)


MANIFEST = "manifest.json"
SCORED_ROLES = ("single", "original")
"""Manifest roles of the scenes a split scores (a group is named after them)."""


def manifest_row(scene) -> dict:
    """A scene's row in its split's manifest (generated and imported splits alike; each adds its own keys)."""
    ident = scene.identity
    return {
        "token": ident.token,
        "role": ident.role.value,
        "family": ident.family,
        "difficulty": ident.difficulty,
        "log_id": ident.log_id,
        "timestamp_us": ident.timestamp_us,
        "original_token": ident.original_token,
        "previous_token": ident.previous_token,
        "followups": [list(p) for p in ident.followup_tokens],
        "command": scene.ego.driving_command.value,
        "num_agents": scene.agents.num_agents,
        "tags": list(ident.tags),
    }


def read_manifest(directory: Path | str) -> dict:
    """The manifest of a generated split directory; the error names the file and what is wrong with it."""
    path = Path(directory) / MANIFEST
    if not path.is_file():
        raise ValueError(f"{path}: no split manifest (is {directory} a generated or exported split directory?)")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    for key in ("config", "scenes"):
        if key not in doc:
            raise ValueError(f"{path}: field {key!r} missing; expected a manifest written by evalkit.scenarios.splits")
    return doc


def scene_files(directory: Path | str) -> list[Path]:
    """Every scene file of a split directory, sorted (the manifest is not one)."""
    return sorted(p for p in Path(directory).glob("*.json") if p.name != MANIFEST)


def scored_rows(manifest: dict) -> list[dict]:
    """The manifest rows of the scenes a split scores, in manifest order."""
    return [row for row in manifest["scenes"] if row["role"] in SCORED_ROLES]


def load_manifest(name: str, num_logs: int | None = None) -> dict:
    """The manifest of a built-in split, generating it first if it is not cached."""
    return read_manifest(ensure_split(name, num_logs))
