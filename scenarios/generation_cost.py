"""How many workers generate a built-in split, and what that costs on this machine: every generation records its
wall time per log (in ``$EVALKIT_CACHE/scenarios/.generation-times.json``, beside the splits and never inside one,
so split bytes do not depend on it), and :func:`estimate_s` answers "how long would this split take here?" from those records, or, on a
machine that has generated nothing yet, from the times measured on evalkit's 2-core development machine.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from evalkit.core.files import atomic_write
from evalkit.core.paths import cache_root

REFERENCE_SECONDS_PER_LOG = {"two_stage": 3.5, "one_stage": 2.9, "train": 3.0}
"""Wall seconds per log with 2 workers on the 2-core development machine (2026-12: navhard 13 min for 225 logs,
navtest 24 min for 500, navtrain 10 min for 200): the estimate before this machine has measured anything."""
REFERENCE_WORKERS = 2


def generation_workers(workers: int | None = None) -> int:
    """The worker processes a generation uses: ``workers``, else ``EVALKIT_WORKERS``, else every core (the output is
    the same whatever the number: each log is made from its own seeds)."""
    if workers is None:
        env = os.environ.get("EVALKIT_WORKERS", "").strip()
        if env:
            if not env.isdigit() or int(env) < 1:
                raise ValueError(f"EVALKIT_WORKERS: expected a whole number >= 1, got {env!r}")
            workers = int(env)
    return max(1, int(workers or os.cpu_count() or 1))


def _path() -> Path:
    return cache_root() / "scenarios" / ".generation-times.json"


def _records() -> dict:
    try:
        doc = json.loads(_path().read_text())
    except (OSError, ValueError):
        return {}
    return doc if isinstance(doc, dict) else {}


def record(name: str, kind: str, logs: int, seconds: float, workers: int) -> None:
    """Note that ``logs`` logs of split ``name`` (of ``kind``) took ``seconds`` with ``workers`` workers."""
    if logs <= 0 or seconds <= 0:
        return
    doc = _records()
    doc[name] = {
        "kind": kind,
        "seconds_per_log": seconds / logs,
        "logs": logs,
        "workers": workers,
        "cpus": os.cpu_count() or 1,
        "measured": time.strftime("%Y-%m-%d"),
    }
    _path().parent.mkdir(parents=True, exist_ok=True)
    atomic_write(_path(), (json.dumps(doc, indent=1, sort_keys=True) + "\n").encode())


def estimate_s(name: str, kind: str, num_logs: int, workers: int) -> tuple[float, str]:
    """Seconds to generate ``num_logs`` logs of split ``name`` with ``workers`` workers here, and where the number
    comes from: this split's own last generation here, another split of its kind generated here, or the reference
    machine. Workers scale the time linearly up to the cores this machine has (generation is CPU-bound)."""
    doc = _records()
    cpus = os.cpu_count() or 1
    same = doc.get(name)
    kin = [r for r in doc.values() if isinstance(r, dict) and r.get("kind") == kind]
    if isinstance(same, dict) and "seconds_per_log" in same:
        base, source = same, f"measured here ({name}, {same.get('measured', '?')})"
    elif kin:
        base = max(kin, key=lambda r: r.get("logs", 0))
        source = f"measured here on a {kind.replace('_', '-')} split ({base.get('measured', '?')})"
    else:
        base = {"seconds_per_log": REFERENCE_SECONDS_PER_LOG[kind], "workers": REFERENCE_WORKERS}
        source = "measured on evalkit's 2-core development machine"
    speedup = min(workers, cpus) / max(1, min(int(base.get("workers", 1)), cpus))
    return float(base["seconds_per_log"]) * num_logs / max(speedup, 1e-9), source
