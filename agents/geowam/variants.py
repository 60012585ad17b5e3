"""The named GeoWAM variants of the paper's ablation (issue 5, §5), each a set of :class:`GeoWAMConfig` overrides.

``evalkit train geowam --variant NAME`` trains one into ``$EVALKIT_CACHE/geowam/NAME``; the agent loads it with
``--agent geowam --param variant=NAME``. ``geowam`` itself is the shipped checkpoint.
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
    "history-1": {"history": 1},
    "history-2": {"history": 2},
    "front-view": {"views": 1},
    "no-ego-status": {"use_ego_status": False},
}
"""Name -> model overrides. ``geowam`` is the shipped checkpoint; ``full`` the same model trained anew (at the
ablation budget, so the variants have a control trained alike); ``no-future`` plans from history tokens only; ``no-stop-grad`` lets the planning loss
reshape the predicted future tokens; ``rgb-forecast`` forecasts future images instead of point maps (image-space
WAM); ``history-K`` sees K frames; ``front-view`` the front camera only; ``no-ego-status`` images only, as the paper."""


def variant_overrides(name: str) -> dict:
    if name not in VARIANTS:
        raise ValueError(f"unknown GeoWAM variant {name!r}; expected one of {', '.join(VARIANTS)}")
    return dict(VARIANTS[name])


def variant_checkpoint(name: str) -> Path:
    """Where ``evalkit train geowam --variant NAME`` writes (and the agent looks for) that variant."""
    variant_overrides(name)
    return cache_root() / "geowam" / name


def resolve_checkpoint(checkpoint: str | Path | None = None, variant: str | None = None) -> Path:
    """The checkpoint a user means: an explicit path, else a trained variant's place, else the shipped one."""
    from agents.geowam.train import DEFAULT_CHECKPOINT

    if checkpoint and variant:
        raise ValueError("geowam: pass checkpoint=PATH or variant=NAME, not both")
    if checkpoint:
        return Path(checkpoint)
    if variant and variant != "geowam":
        return variant_checkpoint(variant)
    return DEFAULT_CHECKPOINT
