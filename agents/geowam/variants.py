"""The named GeoWAM variants of evalkit's ablation, each a set of :class:`GeoWAMConfig` overrides.

``evalkit train geowam --variant NAME [--seed K]`` trains one into ``$EVALKIT_CACHE/geowam/NAME[-seedK]``; the agent
loads it with ``--agent geowam --param variant=NAME [--param seed=K]``, preferring the package's shipped copy
(``checkpoints/ablation/NAME-seedK``). ``geowam`` itself is the shipped checkpoint.
"""

from __future__ import annotations

from pathlib import Path

from evalkit.core.paths import cache_root

VARIANTS: dict[str, dict] = {
    "geowam": {},
    "full": {},
    "no-future": {"use_future_geometry": False},
    "no-stop-grad": {"stop_gradient": False},
    "rgb-forecast": {"future_target": "rgb"},
    "absolute-forecast": {"future_residual": False},
    "history-1": {"history": 1},
    "history-2": {"history": 2},
    "front-view": {"views": 1},
    "no-ego-status": {"use_ego_status": False},
}
"""Name -> model overrides: this project's reading of the paper's design choices (the paper has no ablation table).
``geowam`` is the shipped checkpoint; ``full`` the same model trained anew at the ablation budget (the variants'
like-for-like control); ``no-future`` plans from history tokens only; ``no-stop-grad`` lets the planning loss
reshape the predicted future tokens; ``rgb-forecast`` forecasts future images instead of point maps (image-space
WAM); ``absolute-forecast`` decodes future points outright instead of correcting the ego-motion warp (the first
design); ``history-K`` sees K frames; ``front-view`` the front camera only; ``no-ego-status`` images only, as the
paper's model."""

SHIPPED_VARIANTS = Path(__file__).resolve().parent / "checkpoints" / "ablation"
"""Variant checkpoints shipped with the package (``NAME-seedK``), so the ablation sweep replays without training."""


def variant_overrides(name: str) -> dict:
    if name not in VARIANTS:
        raise ValueError(f"unknown GeoWAM variant {name!r}; expected one of {', '.join(VARIANTS)}")
    return dict(VARIANTS[name])


def _stem(name: str, seed: int) -> str:
    return name if seed == 0 else f"{name}-seed{seed}"


def variant_checkpoint(name: str, seed: int = 0) -> Path:
    """Where ``evalkit train geowam --variant NAME [--seed K]`` writes that variant: ``$EVALKIT_CACHE/geowam/NAME``
    (seed 0) or ``.../NAME-seedK``."""
    variant_overrides(name)
    return cache_root() / "geowam" / _stem(name, int(seed))


def shipped_variant(name: str, seed: int = 0) -> Path:
    variant_overrides(name)
    return SHIPPED_VARIANTS / f"{name}-seed{int(seed)}"


def resolve_checkpoint(
    checkpoint: str | Path | None = None, variant: str | None = None, seed: int | None = None
) -> Path:
    """The checkpoint a user means: an explicit path, else a variant's (its shipped checkpoint of that seed when
    the package has one, else the one trained into the cache), else the shipped GeoWAM."""
    from evalkit.agents.geowam.settings import DEFAULT_CHECKPOINT

    if checkpoint and variant:
        raise ValueError("geowam: pass checkpoint=PATH or variant=NAME, not both")
    if seed is not None and not variant:
        raise ValueError("geowam: seed=K picks one of a variant's retrained checkpoints; pass variant=NAME with it")
    if checkpoint:
        return Path(checkpoint)
    if variant and (variant != "geowam" or seed is not None):
        shipped = shipped_variant(variant, seed or 0)
        if shipped.with_suffix(".safetensors").is_file():
            return shipped
        return variant_checkpoint(variant, seed or 0)
    return DEFAULT_CHECKPOINT
