"""Where evalkit keeps what it can rebuild: generated splits, rendered training clips, trained checkpoints."""

from __future__ import annotations

import os
from pathlib import Path


def cache_root() -> Path:
    """``$EVALKIT_CACHE``, default ``~/.cache/evalkit``."""
    return Path(os.environ.get("EVALKIT_CACHE", Path.home() / ".cache" / "evalkit"))
