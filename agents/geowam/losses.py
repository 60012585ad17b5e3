"""GeoWAM's losses (the paper's point, normal, distillation and planning losses; ``docs/geowam.md``).

L = L_pt(current) + L_pt(future) + lambda_d L_distill + 5 L_traj + 5 L_pose, where the point loss is DVGT's
``PointInEgoNLoss``: Euclidean regression + confidence-aware term (gamma 1, alpha 0.2, c = 1 + exp) + multi-scale
normal consistency, on valid pixels, with the 98 % quantile outlier filter. Metric targets are scaled by 0.1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from evalkit.agents.geowam.data import OBJECT_MIN_HEIGHT_M, SCALE

GAMMA = 1.0
ALPHA = 0.2
QUANTILE = 0.98
MIN_VALID = 100
TRAJ_WEIGHT = 5.0
POSE_WEIGHT = 5.0


def _filtered_mean(values: torch.Tensor, weights: torch.Tensor | None = None) -> torch.Tensor:
    """Mean (weighted by ``weights``) of the values below their 98 % quantile (all of them when that would keep
    1,000 or fewer)."""
    values = values.clamp(max=100.0)
    keep = torch.ones_like(values, dtype=torch.bool)
    if values.numel() > 1000:
        below = values < torch.quantile(values.detach(), QUANTILE)
        if below.sum() > 1000:
            keep = below
    if weights is None:
        return values[keep].mean()
    w = weights[keep]
    return (values[keep] * w).sum() / w.sum()


def _cross(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Cross product over dim 1 of (N, 3, H, W) tensors, written out (several times faster than torch.cross here)."""
    return torch.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        dim=1,
    )


def _normals(points: torch.Tensor) -> torch.Tensor:
    """Four unnormalised normals per pixel from the cross products of neighbour differences: (N, 4, 3, H, W)."""
    p = F.pad(points, (1, 1, 1, 1))
    center = p[..., 1:-1, 1:-1]
    up, down = p[..., :-2, 1:-1] - center, p[..., 2:, 1:-1] - center
    left, right = p[..., 1:-1, :-2] - center, p[..., 1:-1, 2:] - center
    pairs = [(up, left), (left, down), (down, right), (right, up)]
    return torch.stack([_cross(a, b) for a, b in pairs], dim=1)


def _cosine(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    """cos between (N, 4, 3, H, W) vectors over dim 2; |x| is sqrt(x.x + eps^2), so degenerate (zero) normals give
    cos 0 and a finite gradient."""
    dot = (a * b).sum(dim=2)
    return dot / ((a * a).sum(dim=2).add(eps * eps).sqrt() * (b * b).sum(dim=2).add(eps * eps).sqrt())


def _normal_valid(mask: torch.Tensor) -> torch.Tensor:
    m = F.pad(mask.float(), (1, 1, 1, 1))
    c = m[..., 1:-1, 1:-1]
    up, down, left, right = m[..., :-2, 1:-1], m[..., 2:, 1:-1], m[..., 1:-1, :-2], m[..., 1:-1, 2:]
    return torch.stack([c * up * left, c * left * down, c * down * right, c * right * up], dim=1) > 0


def normal_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean (1 - cos) between predicted and true surface normals at strides 1, 2, 4 (N, 3, H, W; mask N, H, W)."""
    losses = []
    for s in (1, 2, 4):
        p, t, m = pred[..., ::s, ::s], target[..., ::s, ::s], mask[..., ::s, ::s]
        valid = _normal_valid(m)
        cos = _cosine(_normals(p), _normals(t))
        if valid.sum() < 10:
            losses.append(pred.sum() * 0.0)
            continue
        losses.append((1.0 - cos[valid]).clamp(min=0.0, max=2.0).mean())
    return torch.stack(losses).mean()


def object_weights(target: torch.Tensor, mask: torch.Tensor, object_weight: float) -> torch.Tensor | None:
    """Per-pixel weights (N, H, W): ``object_weight`` where the true point (N, 3, H, W) [x0.1 m, ego frame] is more
    than :data:`~evalkit.agents.geowam.data.OBJECT_MIN_HEIGHT_M` above the ground (vehicles, pedestrians, static
    objects, light heads), 1 elsewhere;
    None for weight 1. A few percent of the pixels are objects, and the plain mean lets the flat ground drown them."""
    if object_weight == 1.0:
        return None
    return torch.where((target[:, 2] > OBJECT_MIN_HEIGHT_M * SCALE) & mask, object_weight, 1.0).to(target.dtype)


def point_loss(
    pred: torch.Tensor,
    conf: torch.Tensor,
    target: torch.Tensor,
    mask: torch.Tensor,
    weights: torch.Tensor | None = None,
) -> dict[str, torch.Tensor]:
    """Point-map loss on (N, 3, H, W) predictions, confidence (N, H, W), targets and masks, the regression and
    confidence terms weighted per pixel by ``weights`` (N, H, W) when given; zero when fewer than 100 pixels are
    valid. Returns the three terms and their sum."""
    zero = pred.sum() * 0.0
    if mask.sum() < MIN_VALID:
        return {"reg": zero, "conf": zero, "normal": zero, "total": zero}
    err = (pred - target).norm(dim=1)[mask]
    c = conf[mask]
    w = None if weights is None else weights[mask]
    reg = _filtered_mean(err, w)
    conf_term = _filtered_mean(GAMMA * err * c - ALPHA * torch.log(c), w)
    normal = normal_loss(pred, target, mask)
    return {"reg": reg, "conf": conf_term, "normal": normal, "total": reg + conf_term + normal}


def distillation_loss(predicted: list[torch.Tensor], targets: list[torch.Tensor]) -> torch.Tensor:
    """Mean over levels, steps, views and patches of 1 - cos(prediction, stop-gradient target)."""
    terms = [(1.0 - F.cosine_similarity(p, t.detach(), dim=-1)).mean() for p, t in zip(predicted, targets)]
    return torch.stack(terms).mean()


def rgb_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """The image-space variant's future term: mean L1 over RGB in [0, 1] (every pixel; sky included)."""
    return (pred - target).abs().mean()


def wrapped(diff: torch.Tensor) -> torch.Tensor:
    return torch.atan2(torch.sin(diff), torch.cos(diff))


def trajectory_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 over F x (x, y [x0.1 m], yaw [rad, wrapped difference])."""
    return torch.cat(
        [(pred[..., :2] - target[..., :2]).abs(), wrapped(pred[..., 2:] - target[..., 2:]).abs()], -1
    ).mean()


def pose_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 on the history relative poses (dx, dy [x0.1 m], dyaw [rad]), frame 0 excluded by construction."""
    return trajectory_loss(pred, target)


def total_loss(
    out: dict,
    batch: dict,
    distill_targets: list[torch.Tensor] | None,
    lambda_distill: float = 1.0,
    object_weight: float = 1.0,
) -> dict[str, torch.Tensor]:
    """All terms. ``batch``: points (B, K, V, 3, H, W), valid (B, K, V, H, W), future_points / future_valid
    (B, F, V, 3, H, W), future_images (same, RGB in [0, 1], image-space variant), trajectory (B, F, 3),
    relative_pose (B, K-1, 3). The dense future terms cover the steps the model decoded (``out["future_decoded"]``,
    a subset of the F steps to save CPU); object pixels weigh ``object_weight`` in both point terms."""
    b, k, v = batch["points"].shape[:3]
    h, w = batch["points"].shape[-2:]
    target, mask = batch["points"].reshape(-1, 3, h, w), batch["valid"].reshape(-1, h, w)
    cur = point_loss(
        out["points"].reshape(-1, 3, h, w),
        out["conf"].reshape(-1, h, w),
        target,
        mask,
        object_weights(target, mask, object_weight),
    )
    terms = {"pt_current": cur["total"]}
    if "future_points" in out:
        steps = out["future_decoded"]
        fp, fc = out["future_points"], out["future_conf"]
        target = batch["future_points"][:, steps].reshape(-1, 3, h, w)
        mask = batch["future_valid"][:, steps].reshape(-1, h, w)
        fut = point_loss(
            fp.reshape(-1, 3, h, w), fc.reshape(-1, h, w), target, mask, object_weights(target, mask, object_weight)
        )
        terms["pt_future"] = fut["total"]
        if distill_targets is not None:
            terms["distill"] = lambda_distill * distillation_loss(out["future_tokens"], distill_targets)
    if "future_rgb" in out:
        terms["rgb_future"] = rgb_loss(out["future_rgb"], batch["future_images"][:, out["future_decoded"]])
    terms["traj"] = TRAJ_WEIGHT * trajectory_loss(out["trajectory"], batch["trajectory"])
    if out["relative_pose"].numel():  # K = 1 has no relative pose
        terms["pose"] = POSE_WEIGHT * pose_loss(out["relative_pose"], batch["relative_pose"])
    terms["total"] = sum(terms.values())
    return terms
