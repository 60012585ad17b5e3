"""GeoWAM's configuration types, apart from the model and the training code so that reading a configuration (a
sweep's ``train --if-missing`` setup, ``evalkit train`` checking its arguments) costs no torch import."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

from evalkit.core.checks import require_int, require_number

CHECKPOINT_VERSION = 2
"""2: the future forecast corrects the ego-motion warp (``future_residual``); v1 checkpoints decode it outright."""
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "geowam-m64"
"""The shipped checkpoint (without extension)."""


@dataclass(frozen=True)
class GeoWAMConfig:
    dim: int = 64
    heads: int = 4
    views: int = 4
    history: int = 3
    future: int = 8
    height: int = 32
    width: int = 64
    ego_tokens: int = 2
    encoder_groups: int = 3
    decoder_layers: int = 3
    action_layers: int = 2
    dpt_channels: int = 32
    use_future_geometry: bool = True
    """Variant switch: False plans from history tokens only (no future-geometry branch)."""
    stop_gradient: bool = True
    """Variant switch: False lets planning losses reshape the predicted future tokens."""
    future_target: str = "geometry"
    """Variant switch: "geometry" (point maps + feature distillation) or "rgb" (image-space forecasting: the
    decoder's tokens are trained to render the future RGB frames instead)."""
    use_ego_status: bool = True
    """Condition the action branch and the trajectory head on the current ego status (speed, acceleration,
    driving command), as every NAVSIM camera agent is; the paper's model sees images only (set False)."""
    future_residual: bool = True
    """Forecast each future point map as a correction to the ego-motion warp of the current prediction (a learned
    per-pixel blend of the warp, "the world holds still", and the static copy, "the view holds still", plus a
    residual; zero-initialised, so the untrained forecast is the warp). False: the decoder's tokens are decoded
    into future points outright, as the first design did."""

    def __post_init__(self):
        if self.future_target not in ("geometry", "rgb"):
            raise ValueError(f"GeoWAMConfig.future_target: expected 'geometry' or 'rgb', found {self.future_target!r}")
        if not 1 <= self.history <= 3:
            raise ValueError(f"GeoWAMConfig.history: expected 1..3 frames, found {self.history}")
        if not 1 <= self.views <= 4:
            raise ValueError(f"GeoWAMConfig.views: expected 1..4 cameras, found {self.views}")

    @property
    def grid(self) -> tuple[int, int]:
        return self.height // 8, self.width // 8

    @property
    def patches(self) -> int:
        return self.grid[0] * self.grid[1]

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 2100
    batch: int = 4
    lr: float = 5e-4
    weight_decay: float = 0.05
    warmup_fraction: float = 0.05
    geometry_warmup_steps: int = 300
    """Only the current-frame point loss and the pose loss before this step (the encoder's anchor)."""
    lambda_distill: float = 1.0
    future_subset: int = 2
    """Future steps with the dense point loss per iteration (distillation uses all 8)."""
    grad_clip: float = 1.0
    object_weight: float = 4.0
    """Weight of object pixels (true point above 0.3 m) in the point-map losses (1: every pixel alike)."""
    moving_objects: bool = True
    """Train on clips with moving vehicles added where navtrain has few (:mod:`evalkit.agents.geowam.augment`)."""
    checkpoint_every: int = 100
    """Steps between the resumable training states (``OUT.state.*``); an interrupted training resumes from the last."""
    seed: int = 0
    model: dict = field(default_factory=dict)
    """Overrides of :class:`GeoWAMConfig` fields (variants: use_future_geometry, stop_gradient, ...)."""

    def __post_init__(self):
        """Every field checked before any work (a bad value once crashed only after the clips were rendered)."""
        require_int("steps", self.steps, minimum=1)
        require_int("batch", self.batch, minimum=1)
        require_number("lr", self.lr, positive=True)
        require_number("weight_decay", self.weight_decay, minimum=0.0)
        require_number("warmup_fraction", self.warmup_fraction, minimum=0.0, maximum=1.0)
        require_int("geometry_warmup_steps", self.geometry_warmup_steps, minimum=0)
        require_number("lambda_distill", self.lambda_distill, minimum=0.0)
        require_int("future_subset", self.future_subset, minimum=1, maximum=8)
        require_number("grad_clip", self.grad_clip, positive=True)
        require_number("object_weight", self.object_weight, minimum=1.0)
        require_int("checkpoint_every", self.checkpoint_every, minimum=1)
        require_int("seed", self.seed)
        if not isinstance(self.model, dict):
            raise ValueError(f"model: expected a mapping of GeoWAMConfig fields, got {self.model!r}")


def changed_fields(recorded: dict, cfg: TrainConfig) -> list[str]:
    """The TrainConfig fields in which a recorded training config (a checkpoint's or state's JSON) differs from ``cfg``."""
    wanted = json.loads(json.dumps(asdict(cfg)))
    return sorted(k for k in set(wanted) | set(recorded) if recorded.get(k) != wanted.get(k))
