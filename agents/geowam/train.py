"""Training GeoWAM on navtrain (``shared/specs/geowam.md`` §7.3-7.4) and writing a safetensors checkpoint.

The checkpoint is ``NAME.safetensors`` beside ``NAME.json`` (:mod:`agents.checkpoint_io`); :func:`load_checkpoint`
rebuilds the model from both and refuses mismatched files with a message that says how to train one.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from agents.checkpoint_io import CheckpointError, checkpoint_stem, read_checkpoint, save_checkpoint
from agents.geowam.data import HISTORY_STEPS
from agents.geowam.losses import total_loss
from agents.geowam.model import GeoWAM, GeoWAMConfig, flush_denormals
from evalkit.core.checks import require_int, require_number

CHECKPOINT_FORMAT = "evalkit.geowam-checkpoint"
CHECKPOINT_VERSION = 1
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "geowam-m64"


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
        require_int("seed", self.seed)
        if not isinstance(self.model, dict):
            raise ValueError(f"model: expected a mapping of GeoWAMConfig fields, got {self.model!r}")


def _batch(data: dict, idx: np.ndarray, cfg: GeoWAMConfig) -> dict[str, torch.Tensor]:
    """The last ``cfg.history`` of the clips' history frames and their first ``cfg.views`` cameras."""
    k, v, h = cfg.history, cfg.views, len(HISTORY_STEPS)
    img = torch.from_numpy(data["images"][idx][:, :, :v]).float().div_(255.0).permute(0, 1, 2, 5, 3, 4)  # (B, T, V, 3, H, W)
    pts = torch.from_numpy(data["points"][idx][:, :, :v].astype(np.float32)).permute(0, 1, 2, 5, 3, 4)
    valid = torch.from_numpy(data["valid"][idx][:, :, :v])
    windows = torch.stack([img[:, h + j - k + 1 : h + j + 1] for j in range(img.shape[1] - h)], dim=1)  # ends at t+1 .. t+F
    return {
        "images": img[:, h - k : h], "windows": windows, "points": pts[:, h - k : h], "valid": valid[:, h - k : h],
        "future_points": pts[:, h:], "future_valid": valid[:, h:], "future_images": img[:, h:],
        "trajectory": torch.from_numpy(data["trajectory"][idx]),
        "relative_pose": torch.from_numpy(data["relative_pose"][idx][:, h - k :]),
        "ego_status": torch.from_numpy(data["ego_status"][idx]),
    }


def _lr(step: int, cfg: TrainConfig) -> float:
    warm = max(1, int(cfg.warmup_fraction * cfg.steps))
    if step < warm:
        return cfg.lr * (step + 1) / warm
    progress = (step - warm) / max(1, cfg.steps - warm)
    return 1e-8 + 0.5 * (cfg.lr - 1e-8) * (1 + math.cos(math.pi * progress))


def train(data: dict, cfg: TrainConfig, out: Path, progress=None) -> dict:
    """Train from clips ``data`` (see :mod:`agents.geowam.data`) and write ``out``.safetensors / .json."""
    with flush_denormals():
        return _train(data, cfg, out, progress)


def _train(data: dict, cfg: TrainConfig, out: Path, progress=None) -> dict:
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model_cfg = GeoWAMConfig(**cfg.model)
    model = GeoWAM(model_cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    n = len(data["images"])
    log, start = [], time.perf_counter()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(str(out) + ".loss.jsonl", "w") as loss_log:  # written as training goes, to follow a long run
        for step in range(cfg.steps):
            for group in opt.param_groups:
                group["lr"] = _lr(step, cfg)
            idx = rng.choice(n, size=min(cfg.batch, n), replace=False)
            batch = _batch(data, idx, model_cfg)
            warm = step < cfg.geometry_warmup_steps
            subset = sorted(rng.choice(model_cfg.future, size=cfg.future_subset, replace=False).tolist())
            out_m = model(batch["images"], batch["ego_status"], future_steps=subset)
            distill = model_cfg.use_future_geometry and model_cfg.future_target == "geometry"
            targets = model.encode_targets(batch["windows"]) if distill and not warm else None
            terms = total_loss(out_m, batch, targets, cfg.lambda_distill)
            loss = terms["pt_current"] + terms.get("pose", 0.0) if warm else terms["total"]
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            log.append({"step": step, "loss": float(loss.detach()), **{k: float(v.detach()) for k, v in terms.items()}})
            loss_log.write(json.dumps(log[-1]) + "\n")
            loss_log.flush()
            if progress:
                progress(step + 1, cfg.steps, log[-1])
    metrics = {"train_seconds": time.perf_counter() - start, "final": log[-1] if log else {},
               "mean_last_50": {k: float(np.mean([r[k] for r in log[-50:] if k in r])) for k in (log[-1] if log else {})}}
    save_geowam(model, cfg, metrics, out)
    return metrics


def save_geowam(model: GeoWAM, cfg: TrainConfig, metrics: dict, out: Path) -> None:
    meta = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION, "model": model.cfg.to_dict(),
            "train": asdict(cfg), "metrics": metrics}
    save_checkpoint(out, model.state_dict(), meta)


HOW_TO_TRAIN = "train one with `evalkit train geowam` (see the README) or pass checkpoint=PATH"


def load_checkpoint(path: Path | str = DEFAULT_CHECKPOINT) -> GeoWAM:
    """The model of ``path``(.safetensors + .json). Tensors only: nothing is unpickled."""
    weights, meta = read_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "GeoWAM", HOW_TO_TRAIN)
    try:
        model = GeoWAM(GeoWAMConfig(**meta["model"]))
        model.load_state_dict(weights)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(f"{checkpoint_stem(path)}: incompatible with this GeoWAM ({exc}); {HOW_TO_TRAIN}") from None
    return model.eval()
