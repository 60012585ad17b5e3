"""One reader of run directories, for everything that opens a finished (or interrupted) run.

A run directory holds ``run.json`` (the configuration, written first), ``groups/GROUP.json`` (one per finished
group, written as each finishes) and, once the run is complete, ``summary.json``, ``scores.parquet``,
``scores.csv``, ``leaderboard.md`` and ``trajectories.json``, with ``summary.json`` last: a directory with a
summary is complete. A *slim* run (a sweep's shipped cell) holds only ``run.json``,
``summary.json`` and ``scores.parquet``, whose rows carry their groups' scores: its groups are read back from the
table. While a process writes it, it holds ``.lock`` (an advisory lock, released by the kernel however
the process ends).
"""

from __future__ import annotations

import json
import os
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from evalkit.core.files import atomic_write, remove_temporaries
from evalkit.results.records import GroupResult, SceneRecord
from evalkit.results.runfiles import RunFileError, RunMeta, RunSummary

LOCK = ".lock"


class RunDirError(ValueError):
    """A directory that is not the run it was expected to be; the message names the directory and what is missing."""


def write_json(path: Path, doc: dict) -> None:
    atomic_write(path, (json.dumps(doc, indent=1, allow_nan=True, default=str) + "\n").encode())


@dataclass(frozen=True)
class RunDir:
    path: Path

    def __post_init__(self):
        object.__setattr__(self, "path", Path(self.path))

    @staticmethod
    def is_run(path: Path | str) -> bool:
        """Whether ``path`` holds a run (finished or not)."""
        return (Path(path) / "run.json").is_file()

    def holds_anything(self) -> bool:
        """Whether the directory holds anything of a run (more than a lock or half-written temporaries)."""
        return self.path.is_dir() and any(p.name != LOCK and not p.name.startswith(".") for p in self.path.iterdir())

    @contextmanager
    def locked(self):
        """Hold the directory's lock for writing: a second process writing the same run directory (two
        ``--resume``) is refused. Temporaries of an earlier, killed writer are removed once the lock is held."""
        import fcntl

        self.path.mkdir(parents=True, exist_ok=True)
        lock = self.path / LOCK
        with open(lock, "a+") as fh:
            try:
                fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                raise RunDirError(
                    f"{self.path}: another evalkit process is writing this run directory; "
                    "wait for it to finish (or stop it) before resuming"
                ) from None
            remove_temporaries(self.path)
            fh.seek(0), fh.truncate(), fh.write(f"{os.getpid()}\n"), fh.flush()
            try:
                yield self
            finally:
                if lock.exists():
                    lock.unlink()

    @property
    def finished(self) -> bool:
        return (self.path / "summary.json").is_file()

    def _json(self, name: str, what: str) -> dict:
        path = self.path / name
        if not path.is_file():
            raise RunDirError(f"{self.path}: no {name} (is it {what}?)")
        try:
            return json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise RunDirError(f"{path}: not valid JSON ({exc})") from None

    def meta(self) -> RunMeta:
        """``run.json``: the configuration, its hash and the metric version the run was started with."""
        return self._typed(RunMeta, "run.json", "an evalkit run directory")

    def summary(self) -> RunSummary:
        """``summary.json``: the finished run's scores, counts and provenance."""
        return self._typed(RunSummary, "summary.json", "a finished evalkit run directory")

    def _typed(self, cls, name: str, what: str):
        try:
            return cls.from_json(self._json(name, what), str(self.path / name))
        except RunFileError as exc:
            raise RunDirError(str(exc)) from None

    def write_meta(self, meta: RunMeta) -> None:
        write_json(self.path / "run.json", meta.to_json())

    def write_summary(self, summary: RunSummary) -> None:
        """Written last of a run's files: its presence means the run is complete."""
        write_json(self.path / "summary.json", summary.to_json())

    def stale_split(self, split: str) -> str | None:
        """What this run was scored on (:func:`~evalkit.scenarios.splits.scored_on`) when it is not ``split``'s
        current version and, for recorded logs, traffic rules (``"an unrecorded split version"`` for a run from before
        runs recorded it), None when both are current: such a run's groups are not what the split now scores, so it
        is never resumed, reused or taken as finished."""
        from evalkit.scenarios.splits import describe_scoring, split_version, traffic_rules_version

        meta = self.meta()
        old = meta.split_version or "an unrecorded split version"
        rules = meta.traffic_rules_version
        if old == split_version(split) and rules == traffic_rules_version(split):
            return None
        return describe_scoring(old, rules)

    def stale_for(self, cfg) -> str | None:
        """Why this run is not a run of ``cfg`` (a :class:`~evalkit.config.RunConfig`) as the code now scores it,
        in words: scored on another version of the split (:meth:`stale_split`) or under another version of its
        headline metric; None when it is current."""
        old = self.stale_split(cfg.split)
        if old is not None:
            return f"scored on {old}"
        version, now = self.meta().metric_version, cfg.score_definition.version
        return None if version == now else f"scored under {version}, not {now}"

    def config(self) -> dict:
        """The run's configuration as written (a finished run's summary has it too)."""
        return self.meta().config

    def group_path(self, group_id: str) -> Path:
        return self.path / "groups" / f"{group_id}.json"

    def has_group(self, group_id: str) -> bool:
        return self.group_path(group_id).is_file()

    def write_group(self, group: GroupResult) -> None:
        write_json(self.group_path(group.id), group.to_json())

    def _read_group(self, group_id: str, build):
        """``build`` of the group file's JSON; a missing or malformed file is a RunDirError naming it."""
        path = self.group_path(group_id)
        try:
            return build(json.loads(path.read_text()))
        except FileNotFoundError:
            raise RunDirError(f"{self.path}: no group {group_id!r} (expected {path})") from None
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise RunDirError(f"{path}: not a group result ({type(exc).__name__}: {exc})") from None

    @property
    def slim(self) -> bool:
        """A finished run kept as its table only (no ``groups/``, as a sweep ships its cells with ``pack: tables``):
        its groups are read back from ``scores.parquet``."""
        return not (self.path / "groups").is_dir() and (self.path / "scores.parquet").is_file()

    def _table_groups(self) -> dict[str, GroupResult]:
        path = self.path / "scores.parquet"
        try:
            return _groups_of_table(str(path), path.stat().st_mtime_ns)
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise RunDirError(f"{path}: not a run's scores table ({type(exc).__name__}: {exc})") from None

    def group(self, group_id: str) -> GroupResult:
        if self.slim:
            try:
                return self._table_groups()[group_id]
            except KeyError:
                raise RunDirError(f"{self.path}: no group {group_id!r} in scores.parquet") from None
        return self._read_group(group_id, GroupResult.from_json)

    def group_ids(self) -> list[str]:
        """The groups on disk, sorted by id."""
        if self.slim:
            return sorted(self._table_groups())
        return sorted(p.stem for p in (self.path / "groups").glob("*.json"))

    def _some_ids(self, ids: list[str] | None) -> list[str]:
        ids = self.group_ids() if ids is None else ids
        if not ids:
            raise RunDirError(f"{self.path}: no group files in {self.path / 'groups'}")
        return ids

    def groups(self, ids: list[str] | None = None) -> list[GroupResult]:
        """The group results in ``ids``' order (default: every group on disk, by id); at least one."""
        return [self.group(g) for g in self._some_ids(ids)]

    def group_scores(self) -> dict[str, float]:
        """Every group's headline score by id, read without building its scene records (a sweep's tables and
        marginals need only these: a tenth of the time of :meth:`groups`)."""
        if self.slim:
            return {g: self.group(g).score for g in self._some_ids(None)}
        return {g: self._read_group(g, lambda doc: float(doc["score"])) for g in self._some_ids(None)}

    def record(self, token: str) -> SceneRecord | None:
        """The record of scene ``token``, None when no group of this run has it."""
        for gid in self.group_ids():
            for record in self.group(gid).records:
                if record.token == token:
                    return record
        return None

    def rows(self) -> list[dict]:
        """The flat per-scene rows of ``scores.parquet``."""
        import pyarrow.parquet as pq

        path = self.path / "scores.parquet"
        if not path.is_file():
            raise RunDirError(f"{self.path}: no scores.parquet (is it a finished evalkit run directory?)")
        # ParquetFile, not read_table: read_table goes through pyarrow.dataset, which imports pandas (~0.8 s)
        return pq.ParquetFile(path).read().to_pylist()


@lru_cache(maxsize=4)
def _groups_of_table(path: str, mtime_ns: int) -> dict[str, GroupResult]:
    """A slim run's groups by id, read once per table version (``mtime_ns`` keys the cache)."""
    import pyarrow.parquet as pq

    from evalkit.results.tables import groups_from_rows

    return {g.id: g for g in groups_from_rows(pq.ParquetFile(path).read().to_pylist(), path)}
