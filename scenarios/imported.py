"""User splits imported from recorded driving: ``evalkit scenarios import SOURCE PATH... --split NAME``.

An imported split is a split like the built-in ones (scene format v1 and a manifest) in the cache beside them, under
``scenarios/imported/NAME-HASH/``, and every command takes it by name. HASH covers the converter's version, the
source, the options and every source file's bytes, so a changed file or converter makes another split version and
is never mixed with old scenes (runs record the version, as for built-in splits). ``scenarios/imported/NAME.json``
says which directory the name means now; it is written last, after the split's manifest, so an interrupted import
leaves at most a ``.partial`` directory that no command takes for a split. A source file that cannot be read, or a
log that gives no scene, is recorded in the manifest's ``skipped`` with the reason, and the import goes on.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from evalkit.core.files import atomic_write
from evalkit.core.paths import cache_root
from evalkit.scenarios.schema import FORMAT_VERSION, save_scene
from evalkit.scenarios.splits import manifest_row

CONVERTER_VERSION = "real-1"
SOURCES = ("av2", "av2-sensor", "commonroad")
MANIFEST = "manifest.json"


class SplitImportError(ValueError):
    """An import that cannot start (no files, an unknown source, a bad name); the message says what to change."""


@dataclass(frozen=True)
class ImportOptions:
    source: str
    stages: int = 1
    stride_s: float = 1.0
    """Seconds between scored frames of a log."""
    ego: str = "auto"
    """CommonRoad: ``auto`` (every recorded vehicle that covers a frame) or one obstacle id."""

    def __post_init__(self):
        if self.source not in SOURCES:
            raise SplitImportError(f"source: expected one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.stages not in (1, 2):
            raise SplitImportError(
                f"stages: expected 1 (every frame of the logs) or 2 (groups with follow-ups), got {self.stages!r}"
            )
        if not (isinstance(self.stride_s, (int, float)) and self.stride_s >= 0.1):
            raise SplitImportError(f"stride_s: expected a number of seconds >= 0.1, got {self.stride_s!r}")


def imported_root() -> Path:
    return cache_root() / "scenarios" / "imported"


def pointer(name: str) -> Path:
    return imported_root() / f"{name}.json"


def imported_split(name: str) -> dict | None:
    """``{"directory", "split_version", ...}`` of the imported split ``name``, or None when there is none."""
    path = pointer(name)
    if not path.is_file():
        return None
    doc = json.loads(path.read_text())
    directory = imported_root() / doc["directory"]
    if not (directory / MANIFEST).is_file():
        return None
    return {**doc, "directory": directory}


def split_notes(name: str) -> list[str]:
    """What the sources of the imported split ``name`` lack and the rule that stood in ("no traffic lights in the
    source: TLC is 1", ...), each once; [] for a built-in split or an import without any."""
    found = imported_split(name)
    if found is None:
        return []
    return list(json.loads((found["directory"] / MANIFEST).read_text()).get("notes", []))


def imported_names() -> list[str]:
    return sorted(p.stem for p in imported_root().glob("*.json") if imported_split(p.stem) is not None)


def _source_units(options: ImportOptions, paths: list[Path]) -> list[tuple[str, tuple[Path, ...]]]:
    """(label, files) of every log source under ``paths``: a scenario and its map (AV2), a log folder's files (AV2
    sensor), a scenario file (CommonRoad)."""
    units = []
    for path in paths:
        if not path.exists():
            raise SplitImportError(f"{path}: no such file or folder")
        if options.source in ("av2", "av2-sensor"):
            from evalkit.scenarios.recorded.av2 import SourceError, scenario_files
            from evalkit.scenarios.recorded.av2_sensor import log_folders

            try:
                if options.source == "av2":
                    units += [(str(pq), (pq, mp)) for pq, mp in scenario_files(path)]
                else:
                    units += [
                        (str(folder), tuple(sorted(p for p in folder.rglob("*") if p.is_file())))
                        for folder in log_folders(path)
                    ]
            except SourceError as exc:
                raise SplitImportError(str(exc)) from None
        else:
            files = [path] if path.is_file() else sorted(path.rglob("*.xml"))
            if not files:
                raise SplitImportError(f"{path}: no CommonRoad scenario (*.xml) found")
            units += [(str(f), (f,)) for f in files]
    return units


def _reader(options: ImportOptions) -> Callable:
    if options.source == "av2":
        from evalkit.scenarios.recorded.av2 import read_scenario

        return lambda files: [read_scenario(*files)]
    if options.source == "av2-sensor":
        from evalkit.scenarios.recorded.av2_sensor import read_log

        return lambda files: [read_log(next(f.parent for f in files if f.name == "annotations.feather"))]
    from evalkit.scenarios.recorded.commonroad import read_scenario

    return lambda files: read_scenario(files[0], options.ego)


def converter_digest() -> str:
    """A digest of the converter's own code (this module and :mod:`evalkit.scenarios.recorded`), so a changed
    converter never reuses scenes the old one wrote, whether or not its version was bumped."""
    here = Path(__file__).resolve().parent
    digest = hashlib.sha256()
    for path in [Path(__file__).resolve(), *sorted((here / "recorded").glob("*.py"))]:
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def split_hash(options: ImportOptions, units: list[tuple[str, tuple[Path, ...]]]) -> str:
    """What an imported split is: the converter (version and code), the scene format, the options, every file."""
    blob = [CONVERTER_VERSION, converter_digest(), FORMAT_VERSION, options.__dict__]
    digest = hashlib.sha256(json.dumps(blob, sort_keys=True).encode())
    for _, files in units:
        for f in files:
            digest.update(f.name.encode())
            digest.update(hashlib.sha256(f.read_bytes()).digest())
    return digest.hexdigest()[:10]


def _row(scene) -> dict:
    return {
        **manifest_row(scene),
        "source": {
            "source": scene.extras["source"],
            "ego_id": scene.extras["ego_id"],
            "step": scene.extras["step"],
            "files": scene.extras["source_files"],
        },
    }


def import_split(name: str, options: ImportOptions, paths: list[Path | str], progress=None) -> dict:
    """Import ``paths`` as the user split ``name``; returns what :func:`imported_split` returns for it, plus the
    counts (``scenes``, ``logs``, ``skipped``). An import of files already imported under this name does nothing."""
    from evalkit.scenarios.recorded.av2 import SourceError
    from evalkit.scenarios.recorded.frames import one_stage_scenes, two_stage_scenes
    from evalkit.scenarios.recorded.world import save_world
    from evalkit.scenarios.splits import SPLITS

    if name in SPLITS:
        raise SplitImportError(f"split: {name!r} is a built-in split; choose another name")
    if not name or not all(c.isalnum() or c in "-_." for c in name) or name.startswith("."):
        raise SplitImportError(f"split: {name!r}; expected a name of letters, digits, '-', '_' and '.'")
    units = _source_units(options, [Path(p) for p in paths])
    version = f"{name}-{split_hash(options, units)}"
    final = imported_root() / version
    if (final / MANIFEST).is_file():
        atomic_write(pointer(name), (json.dumps({"directory": version, "split_version": version}) + "\n").encode())
        doc = json.loads((final / MANIFEST).read_text())
        return {**imported_split(name), "scenes": len(doc["scenes"]), "logs": doc["logs"], "skipped": doc["skipped"]}
    partial = imported_root() / f".{version}.partial"
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    read = _reader(options)
    rows, skipped, logs, notes = [], [], 0, {}
    for k, (label, files) in enumerate(units):
        try:
            for log in read(files):
                cut = one_stage_scenes if options.stages == 1 else two_stage_scenes
                scenes = cut(log, name, options.stride_s)
                if not scenes:
                    needs = "4 s" if options.stages == 1 else "8 s"
                    reason = f"no frame with 2 s of log before it and {needs} after it"
                    skipped.append({"file": label, "ego": log.ego_id, "reason": reason})
                    continue
                logs += 1
                notes.update(dict.fromkeys(log.notes))
                save_world(log, partial)
                for scene in scenes:
                    save_scene(scene, partial)
                    rows.append(_row(scene))
        except (SourceError, ValueError) as exc:
            skipped.append({"file": label, "reason": str(exc)})
        if progress:
            progress(k + 1, len(units))
    if not rows:
        shutil.rmtree(partial, ignore_errors=True)
        reasons = "; ".join(f"{s['file']}: {s['reason']}" for s in skipped)
        raise SplitImportError(f"nothing imported from {len(units)} source(s): {reasons}")
    manifest = {
        "split": name,
        "config": {"kind": "one_stage" if options.stages == 1 else "two_stage", **options.__dict__},
        "split_version": version,
        "converter_version": CONVERTER_VERSION,
        "format_version": FORMAT_VERSION,
        "logs": logs,
        "skipped": skipped,
        "notes": list(notes),
        "scenes": rows,
    }
    atomic_write(partial / MANIFEST, (json.dumps(manifest, indent=1) + "\n").encode())
    shutil.rmtree(final, ignore_errors=True)
    partial.rename(final)
    atomic_write(pointer(name), (json.dumps({"directory": version, "split_version": version}) + "\n").encode())
    return {**imported_split(name), "scenes": len(rows), "logs": logs, "skipped": skipped}
