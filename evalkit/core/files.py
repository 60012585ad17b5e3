"""Writing files so that a reader never sees half of one, and JSON-safe plain data."""

from __future__ import annotations

import math
import os
import threading
from pathlib import Path

TMP_MARK = ".tmp"


def remove_temporaries(directory: Path | str) -> int:
    """Remove what :func:`atomic_write` calls a temporary (``.NAME.tmpPID-TID``) under ``directory``, left by a
    writer that was killed or ran out of disk; only safe while no one else writes there. Returns how many."""
    removed = 0
    for tmp in Path(directory).rglob(f".*{TMP_MARK}*"):
        if tmp.is_file():
            tmp.unlink()
            removed += 1
    return removed


def atomic_write(path: Path | str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same directory and one rename: a killed process
    leaves the old file or the new one, never a truncated one. The temporary name is unique per process and thread,
    so concurrent writers of the same path do not collide (the last rename wins)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}{TMP_MARK}{os.getpid()}-{threading.get_ident()}")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


def plain(value):
    """``value`` with every non-finite float replaced by None, through dicts, lists and tuples (as lists): what JSON
    without NaN, and equality between two identical results, need."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def points(value, decimals: int = 1, sign: bool = False, missing: str = "-") -> str:
    """A score in [0, 1] as points of 100 (``0.4567`` -> ``"45.7"``), ``missing`` for None, NaN or inf."""
    if value is None or not math.isfinite(value):
        return missing
    return f"{100 * value:+.{decimals}f}" if sign else f"{100 * value:.{decimals}f}"
