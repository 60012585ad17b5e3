"""Checkpoints of learned agents: ``NAME.safetensors`` (tensors only, never unpickled) beside ``NAME.json`` (format,
version, model and training config, metrics). Loading checks the format and version and says how to train a
missing or incompatible checkpoint."""

from __future__ import annotations

import json
import os
from pathlib import Path


class CheckpointError(RuntimeError):
    pass


def checkpoint_stem(path: Path | str) -> Path:
    """``path`` without a ``.safetensors`` / ``.json`` suffix."""
    return Path(str(path).removesuffix(".safetensors").removesuffix(".json"))


def save_checkpoint(out: Path | str, tensors: dict, meta: dict) -> None:
    from safetensors.torch import save_file

    from evalkit.core.files import atomic_write

    out = checkpoint_stem(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(f"{out}.safetensors.tmp{os.getpid()}")
    save_file({k: v.contiguous() for k, v in tensors.items()}, str(tmp))
    tmp.replace(str(out) + ".safetensors")  # a kill mid-write never leaves a torn checkpoint
    atomic_write(str(out) + ".json", (json.dumps(meta, indent=1) + "\n").encode())


def read_checkpoint(
    path: Path | str, fmt: str, version: int | tuple[int, ...], what: str, how_to_train: str
) -> tuple[dict, dict]:
    """(tensors, metadata) of checkpoint ``path`` of format ``fmt`` and ``version`` (or one of several);
    :class:`CheckpointError` naming the file and ``how_to_train``."""
    versions = (version,) if isinstance(version, int) else tuple(version)
    from safetensors.torch import load_file

    stem = checkpoint_stem(path)
    weights, meta_path = Path(str(stem) + ".safetensors"), Path(str(stem) + ".json")
    if not weights.is_file() or not meta_path.is_file():
        raise CheckpointError(f"no {what} checkpoint at {stem}(.safetensors/.json); {how_to_train}")
    try:
        meta = json.loads(meta_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise CheckpointError(f"{meta_path}: not JSON ({type(exc).__name__}: {exc}); {how_to_train}") from None
    if not isinstance(meta, dict):
        raise CheckpointError(f"{meta_path}: expected a JSON object, found {type(meta).__name__}; {how_to_train}")
    if meta.get("format") != fmt or meta.get("version") not in versions:
        raise CheckpointError(
            f"{meta_path}: format {meta.get('format')!r} v{meta.get('version')!r}, expected {fmt!r} "
            f"v{' or v'.join(map(str, versions))}; "
            f"{how_to_train}"
        )
    try:
        return load_file(str(weights)), meta
    except Exception as exc:  # safetensors raises its own error types for truncated or foreign files
        raise CheckpointError(f"{weights}: unreadable ({exc}); {how_to_train}") from None
