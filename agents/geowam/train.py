"""Training GeoWAM on navtrain (``docs/geowam.md``) and writing a safetensors checkpoint.

The checkpoint is ``NAME.safetensors`` beside ``NAME.json`` (:mod:`evalkit.agents.checkpoint_io`); :func:`load_checkpoint`
rebuilds the model from both and refuses mismatched files with a message that says how to train one.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch

from evalkit.agents.checkpoint_io import CheckpointError, checkpoint_stem, read_checkpoint, save_checkpoint
from evalkit.agents.geowam.data import HISTORY_STEPS
from evalkit.agents.geowam.losses import total_loss
from evalkit.agents.geowam.model import GeoWAM, flush_denormals
from evalkit.agents.geowam.settings import (
    CHECKPOINT_VERSION,
    DEFAULT_CHECKPOINT,
    GeoWAMConfig,
    TrainConfig,
    changed_fields,
)

CHECKPOINT_FORMAT = "evalkit.geowam-checkpoint"
STATE_FORMAT = "evalkit.geowam-training-state"


def _batch(data: dict, idx: np.ndarray, cfg: GeoWAMConfig) -> dict[str, torch.Tensor]:
    """The last ``cfg.history`` of the clips' history frames and their first ``cfg.views`` cameras."""
    k, v, h = cfg.history, cfg.views, len(HISTORY_STEPS)
    img = (
        torch.from_numpy(data["images"][idx][:, :, :v]).float().div_(255.0).permute(0, 1, 2, 5, 3, 4)
    )  # (B, T, V, 3, H, W)
    pts = torch.from_numpy(data["points"][idx][:, :, :v].astype(np.float32)).permute(0, 1, 2, 5, 3, 4)
    valid = torch.from_numpy(data["valid"][idx][:, :, :v])
    windows = torch.stack(
        [img[:, h + j - k + 1 : h + j + 1] for j in range(img.shape[1] - h)], dim=1
    )  # ends at t+1 .. t+F
    return {
        "images": img[:, h - k : h],
        "windows": windows,
        "points": pts[:, h - k : h],
        "valid": valid[:, h - k : h],
        "future_points": pts[:, h:],
        "future_valid": valid[:, h:],
        "future_images": img[:, h:],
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
    """Train from clips ``data`` (see :mod:`evalkit.agents.geowam.data`) and write ``out``.safetensors / .json."""
    with flush_denormals():
        return _train(data, cfg, out, progress)


def _train(data: dict, cfg: TrainConfig, out: Path, progress=None) -> dict:
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model_cfg = GeoWAMConfig(**cfg.model)
    model = GeoWAM(model_cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    n = len(data["images"])
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fingerprint = data_fingerprint(data)
    first, log, seconds = resume_state(out, cfg, fingerprint, model, opt, rng)
    start = time.perf_counter() - seconds
    with open(str(out) + ".loss.jsonl", "w") as loss_log:  # written as training goes, to follow a long run
        for row in log:
            loss_log.write(json.dumps(row) + "\n")
        try:
            for step in range(first, cfg.steps):
                log.append(_step(model, opt, data, cfg, model_cfg, rng, step, n))
                loss_log.write(json.dumps(log[-1]) + "\n")
                loss_log.flush()
                if (step + 1) % cfg.checkpoint_every == 0 and step + 1 < cfg.steps:
                    save_state(out, cfg, fingerprint, model, opt, rng, step + 1, log, time.perf_counter() - start)
                if progress:
                    progress(step + 1, cfg.steps, log[-1])
        except KeyboardInterrupt:  # Ctrl-C: keep every finished step
            save_state(out, cfg, fingerprint, model, opt, rng, len(log), log, time.perf_counter() - start)
            raise
    metrics = {
        "train_seconds": time.perf_counter() - start,
        "resumed_at": first or None,
        "final": log[-1] if log else {},
        "mean_last_50": {k: float(np.mean([r[k] for r in log[-50:] if k in r])) for k in (log[-1] if log else {})},
    }
    save_geowam(model, cfg, metrics, out)
    for path in state_paths(out):
        path.unlink(missing_ok=True)
    return metrics


def _step(model: GeoWAM, opt, data: dict, cfg: TrainConfig, model_cfg: GeoWAMConfig, rng, step: int, n: int) -> dict:
    """One optimiser step; the loss row of the log."""
    for group in opt.param_groups:
        group["lr"] = _lr(step, cfg)
    idx = rng.choice(n, size=min(cfg.batch, n), replace=False)
    batch = _batch(data, idx, model_cfg)
    warm = step < cfg.geometry_warmup_steps
    subset = sorted(rng.choice(model_cfg.future, size=cfg.future_subset, replace=False).tolist())
    out_m = model(batch["images"], batch["ego_status"], future_steps=subset, future_poses=batch["trajectory"])
    distill = model_cfg.use_future_geometry and model_cfg.future_target == "geometry"
    targets = model.encode_targets(batch["windows"]) if distill and not warm else None
    terms = total_loss(out_m, batch, targets, cfg.lambda_distill, cfg.object_weight)
    loss = terms["pt_current"] + terms.get("pose", 0.0) if warm else terms["total"]
    opt.zero_grad()
    loss.backward()
    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
    opt.step()
    return {"step": step, "loss": float(loss.detach()), **{k: float(v.detach()) for k, v in terms.items()}}


def data_fingerprint(data: dict) -> str:
    """A short hash of the clips' shapes and a sample of their bytes: a resumed training must see the same data."""
    import hashlib

    h = hashlib.sha256()
    for key in sorted(data):
        arr = data[key]
        h.update(f"{key}{arr.shape}{arr.dtype}".encode())
        h.update(np.ascontiguousarray(arr[:: max(1, len(arr) // 16)]).tobytes()[: 1 << 20])
    return h.hexdigest()[:16]


def state_paths(out: Path) -> tuple[Path, Path]:
    return Path(f"{out}.state.safetensors"), Path(f"{out}.state.json")


def save_state(
    out: Path, cfg: TrainConfig, fingerprint: str, model: GeoWAM, opt, rng, step: int, log: list[dict], seconds: float
) -> None:
    """The resumable state after ``step`` steps: weights, optimiser moments, both random generators, the loss log."""
    tensors = {f"model.{k}": v for k, v in model.state_dict().items()}
    opt_state = opt.state_dict()
    for i, slot in opt_state["state"].items():
        tensors.update({f"opt.{i}.{k}": torch.as_tensor(v) for k, v in slot.items()})
    tensors["torch_rng"] = torch.get_rng_state()
    meta = {
        "format": STATE_FORMAT,
        "version": CHECKPOINT_VERSION,
        "train": asdict(cfg),
        "data": fingerprint,
        "step": step,
        "seconds": seconds,
        "numpy_rng": rng.bit_generator.state,
        "log": log,
        "param_groups": opt_state["param_groups"],
    }
    tensor_path, meta_path = state_paths(out)
    save_checkpoint(tensor_path.with_name(tensor_path.name.removesuffix(".safetensors")), tensors, meta)


def resume_state(
    out: Path, cfg: TrainConfig, fingerprint: str, model: GeoWAM, opt, rng
) -> tuple[int, list[dict], float]:
    """Load ``OUT.state.*`` into the model, optimiser and generator when it is there: (first step, log so far,
    seconds so far); (0, [], 0.0) without one. A state of another configuration or other clips is refused."""
    tensor_path, meta_path = state_paths(out)
    if not meta_path.is_file():
        return 0, [], 0.0
    stem = tensor_path.with_name(tensor_path.name.removesuffix(".safetensors"))
    how = f"delete {out}.state.* to start again"
    tensors, meta = read_checkpoint(stem, STATE_FORMAT, CHECKPOINT_VERSION, "GeoWAM training state", how)
    changed = changed_fields(meta["train"], cfg)
    if changed:
        raise CheckpointError(
            f"{meta_path}: a training of another configuration (differs in {', '.join(changed)}) stopped "
            f"at step {meta['step']}; resume it with the same config or {how}"
        )
    if meta["data"] != fingerprint:
        raise CheckpointError(f"{meta_path}: a training on other clips stopped at step {meta['step']}; {how}")
    model.load_state_dict({k.removeprefix("model."): v for k, v in tensors.items() if k.startswith("model.")})
    slots: dict = {}
    for key, value in tensors.items():
        if key.startswith("opt."):
            _, i, name = key.split(".", 2)
            slots.setdefault(int(i), {})[name] = value
    opt.load_state_dict({"state": slots, "param_groups": meta["param_groups"]})
    torch.set_rng_state(tensors["torch_rng"])
    rng.bit_generator.state = meta["numpy_rng"]
    return int(meta["step"]), list(meta["log"]), float(meta["seconds"])


def save_geowam(model: GeoWAM, cfg: TrainConfig, metrics: dict, out: Path) -> None:
    meta = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "model": model.cfg.to_dict(),
        "train": asdict(cfg),
        "metrics": metrics,
    }
    save_checkpoint(out, model.state_dict(), meta)


def ship_checkpoint(src: Path | str, dst: Path | str) -> None:
    """A copy of checkpoint ``src`` at ``dst`` with float16 weights (half the bytes: the ablation ships 18 of them);
    loading casts them back to float32, so the copy plans within float16 rounding of the original. The JSON records
    where it came from."""
    weights, meta = read_checkpoint(src, CHECKPOINT_FORMAT, (1, CHECKPOINT_VERSION), "GeoWAM", HOW_TO_TRAIN)
    half = {k: v.half() if v.is_floating_point() else v for k, v in weights.items()}
    save_checkpoint(dst, half, {**meta, "weights_dtype": "float16", "shipped_from": str(src)})


HOW_TO_TRAIN = "train one with `evalkit train geowam` (see the README) or pass checkpoint=PATH"


def load_checkpoint(path: Path | str = DEFAULT_CHECKPOINT) -> GeoWAM:
    """The model of ``path``(.safetensors + .json). Tensors only: nothing is unpickled."""
    weights, meta = read_checkpoint(path, CHECKPOINT_FORMAT, (1, CHECKPOINT_VERSION), "GeoWAM", HOW_TO_TRAIN)
    try:
        model_cfg = dict(meta["model"])
        if meta["version"] == 1:  # before the warp correction: the decoder's tokens decoded outright
            model_cfg.setdefault("future_residual", False)
        model = GeoWAM(GeoWAMConfig(**model_cfg))
        model.load_state_dict(weights)
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise CheckpointError(
            f"{checkpoint_stem(path)}: incompatible with this GeoWAM ({exc}); {HOW_TO_TRAIN}"
        ) from None
    return model.eval()
