"""The ego-motion warp of a point map in torch: the base GeoWAM's future geometry is a correction to.

The same operation as :func:`evalkit.metrics.geometry_forecast.ego_warp_baseline` (the world held still, the ego moved by
its motion: every current point moved into the ego frame of the future time and splatted into each view with a
z-buffer, pixels no point reaches keeping the static copy), batched over samples, steps and views so training can
build it for every batch. Without gradient: the model learns the correction, not the warp.
"""

from __future__ import annotations

import torch

MIN_CAMERA_DEPTH_M = 1e-3


@torch.no_grad()
def ego_warp(
    points: torch.Tensor, poses: torch.Tensor, cam_rotations: torch.Tensor, cam_origins: torch.Tensor, focal_px: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """``points`` (N, V, H, W, 3) [m] in the ego rear-axle frame at t (x forward, y left, z up); ``poses``
    (N, F, 3) the ego poses (x [m], y [m], heading [rad]) at t + k in that frame; ``cam_rotations`` (V, 3, 3)
    camera-to-ego and ``cam_origins`` (V, 3) [m] (camera frame: x optical axis, y image-left, z image-up).
    Returns the warped points (N, F, V, H, W, 3) [m], each step in the ego frame at t + k, and ``covered``
    (N, F, V, H, W): the pixels some moved point reached (the nearest along the camera axis wins; on a tie the
    first source pixel, as the numpy baseline's stable sort)."""
    n, v, h, w, _ = points.shape
    f = poses.shape[1]
    src = points.reshape(n, 1, v * h * w, 3)
    c, s = torch.cos(poses[..., 2])[..., None], torch.sin(poses[..., 2])[..., None]  # (N, F, 1)
    dx, dy = src[..., 0] - poses[..., 0:1], src[..., 1] - poses[..., 1:2]
    moved = torch.stack([c * dx + s * dy, -s * dx + c * dy, src[..., 2].expand(n, f, -1)], dim=-1)  # (N, F, S, 3)
    cam = torch.einsum("nfvsi,vij->nfvsj", moved[:, :, None] - cam_origins[None, None, :, None], cam_rotations)
    depth = cam[..., 0]
    ahead = depth > MIN_CAMERA_DEPTH_M
    safe = torch.where(ahead, depth, torch.ones_like(depth))
    col = torch.floor(-cam[..., 1] / safe * focal_px + w / 2)
    row = torch.floor(-cam[..., 2] / safe * focal_px + h / 2)
    hit = ahead & (col >= 0) & (col < w) & (row >= 0) & (row < h)
    plane = (torch.arange(n * f * v, device=points.device).reshape(n, f, v, 1)) * (h * w)
    target = torch.where(
        hit, plane + row.long().clamp(0, h - 1) * w + col.long().clamp(0, w - 1), torch.zeros_like(plane)
    )
    size = n * f * v * h * w
    best = torch.full((size,), float("inf"), dtype=points.dtype, device=points.device)
    best.scatter_reduce_(0, target[hit], depth[hit], reduce="amin")
    source = torch.arange(v * h * w, device=points.device).expand_as(depth)
    winner = hit & (depth == best[target])
    first = torch.full((size,), v * h * w, dtype=torch.long, device=points.device)
    first.scatter_reduce_(0, target[winner], source[winner], reduce="amin")
    covered = first < v * h * w
    flat_moved = moved.reshape(n * f, v * h * w, 3)
    frame = torch.arange(size, device=points.device) // (v * h * w)  # the (sample, step) of each output pixel
    out = points[:, None].expand(n, f, v, h, w, 3).reshape(size, 3).clone()
    out[covered] = flat_moved[frame[covered], first[covered]]
    return out.reshape(n, f, v, h, w, 3), covered.reshape(n, f, v, h, w)
