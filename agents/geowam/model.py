"""The GeoWAM miniature ("M-64", ``shared/specs/geowam.md`` §7.2): every branch of the paper, shrunk to train on CPUs.

Shapes: B batch, K history frames (2 Hz, oldest first, the last is now), F = 8 future steps, V views,
P = (H/8)(W/8) patches per view, N_e = 2 ego tokens per image (``pose``, ``plan``), D = 64 channels, L = 3 levels.
Point maps are in the ego frame of their own timestamp, x forward, y left, z up, scaled by 0.1.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from evalkit.agents.geowam.data import SCALE
from evalkit.agents.geowam.settings import GeoWAMConfig
from evalkit.agents.geowam.warp import ego_warp
from evalkit.core.sensors.camera import CameraRig


class flush_denormals:
    """Flush subnormal floats to zero inside the block (4-10x faster CPU training, spec §7.8), and restore IEEE
    behaviour afterwards: the flag is process-wide, and leaking it breaks other numeric code."""

    def __enter__(self):
        torch.set_flush_denormal(True)
        return self

    def __exit__(self, *exc):
        torch.set_flush_denormal(False)
        return False


def sinusoidal_2d(h: int, w: int, dim: int) -> torch.Tensor:
    """(h * w, dim) fixed 2-D sinusoidal position embedding (half the channels for rows, half for columns)."""
    quarter = dim // 4
    freq = torch.exp(-math.log(10000.0) * torch.arange(quarter) / quarter)
    ys, xs = torch.meshgrid(torch.arange(h, dtype=torch.float32), torch.arange(w, dtype=torch.float32), indexing="ij")
    parts = [
        torch.sin(ys.reshape(-1, 1) * freq),
        torch.cos(ys.reshape(-1, 1) * freq),
        torch.sin(xs.reshape(-1, 1) * freq),
        torch.cos(xs.reshape(-1, 1) * freq),
    ]
    return torch.cat(parts, dim=1)


class Block(nn.Module):
    """Pre-LN transformer block: self-attention (optionally masked), optional cross-attention, MLP x4."""

    def __init__(self, dim: int, heads: int, cross: bool = False):
        super().__init__()
        self.norm1 = nn.LayerNorm(dim)
        self.attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.cross = cross
        if cross:
            self.norm_q = nn.LayerNorm(dim)
            self.norm_kv = nn.LayerNorm(dim)
            self.cross_attn = nn.MultiheadAttention(dim, heads, batch_first=True)
        self.norm2 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, 4 * dim), nn.GELU(), nn.Linear(4 * dim, dim))

    def forward(
        self, x: torch.Tensor, mask: torch.Tensor | None = None, memory: torch.Tensor | None = None
    ) -> torch.Tensor:
        h = self.norm1(x)
        x = x + self.attn(h, h, h, attn_mask=mask, need_weights=False)[0]
        if self.cross:
            kv = self.norm_kv(memory)
            x = x + self.cross_attn(self.norm_q(x), kv, kv, need_weights=False)[0]
        return x + self.mlp(self.norm2(x))


def causal_frame_mask(frames: int, tokens_per_frame: int, device=None) -> torch.Tensor:
    """(T, T) boolean mask, True where attention is *not* allowed: a token sees its own and earlier frames."""
    frame = torch.arange(frames, device=device).repeat_interleave(tokens_per_frame)
    return frame[None, :] > frame[:, None]


def causal_temporal_cross(layer: Block, x: torch.Tensor, memory: torch.Tensor) -> torch.Tensor:
    """One decoder layer on x (B, S, F, D): causal self-attention over the F steps of each of the S sequences,
    then cross-attention of every token to ``memory`` (B, M, D), then the MLP."""
    b, s, f, d = x.shape
    mask = torch.triu(torch.ones(f, f, dtype=torch.bool, device=x.device), 1)
    seq = x.reshape(b * s, f, d)
    h = layer.norm1(seq)
    seq = seq + layer.attn(h, h, h, attn_mask=mask, need_weights=False)[0]
    y = seq.reshape(b, s * f, d)
    kv = layer.norm_kv(memory)
    y = y + layer.cross_attn(layer.norm_q(y), kv, kv, need_weights=False)[0]
    y = y + layer.mlp(layer.norm2(y))
    return y.reshape(b, s, f, d)


class PatchEmbed(nn.Module):
    """Conv stem 3 -> 32 (3x3 s2) -> 64 (3x3 s2) -> D (2x2 s2): patch 8."""

    def __init__(self, dim: int):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv2d(3, 32, 3, 2, 1), nn.GELU(), nn.Conv2d(32, 64, 3, 2, 1), nn.GELU(), nn.Conv2d(64, dim, 2, 2)
        )

    def forward(self, images: torch.Tensor) -> torch.Tensor:  # (N, 3, H, W) -> (N, P, D)
        return self.net(images).flatten(2).transpose(1, 2)


class GeometryEncoder(nn.Module):
    """Groups of [intra-view, cross-view, causal cross-frame] attention; each group's output is one level."""

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.patch = PatchEmbed(d)
        self.ego = nn.Parameter(torch.randn(cfg.ego_tokens, d) * 0.02)
        self.view_emb = nn.Parameter(torch.randn(cfg.views, d) * 0.02)
        self.time_emb = nn.Parameter(torch.randn(cfg.history, d) * 0.02)
        self.register_buffer("pos", sinusoidal_2d(*cfg.grid, d), persistent=False)
        self.groups = nn.ModuleList(
            nn.ModuleList([Block(d, cfg.heads), Block(d, cfg.heads), Block(d, cfg.heads)])
            for _ in range(cfg.encoder_groups)
        )

    def forward(self, images: torch.Tensor) -> list[torch.Tensor]:
        """images (B, K, V, 3, H, W) float in [0, 1] -> L levels of tokens (B, K, V, N_e + P, D)."""
        b, k, v = images.shape[:3]
        cfg, d = self.cfg, self.cfg.dim
        patches = self.patch(images.flatten(0, 2)).reshape(b, k, v, cfg.patches, d) + self.pos
        ego = self.ego.expand(b, k, v, -1, -1)
        x = torch.cat([ego, patches], dim=3) + self.view_emb[None, None, :v, None] + self.time_emb[None, :k, None, None]
        n = x.shape[3]
        mask = causal_frame_mask(k, n, x.device)
        levels = []
        for intra, cross_view, cross_frame in self.groups:
            x = intra(x.reshape(b * k * v, n, d)).reshape(b, k, v, n, d)
            x = cross_view(x.reshape(b * k, v * n, d)).reshape(b, k, v, n, d)
            y = x.permute(0, 2, 1, 3, 4).reshape(b * v, k * n, d)  # per view, all frames, causal over frames
            x = cross_frame(y, mask=mask).reshape(b, v, k, n, d).permute(0, 2, 1, 3, 4)
            levels.append(x)
        return levels


class FutureGeometryDecoder(nn.Module):
    """Learned queries + time, view and 2-D embeddings -> causal temporal self-attention -> cross-attention to the
    history memory -> per-level output projections W_l."""

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.q_geom = nn.Parameter(torch.randn(cfg.patches, d) * 0.02)
        self.time_emb = nn.Parameter(torch.randn(cfg.future, d) * 0.02)
        self.view_emb = nn.Parameter(torch.randn(cfg.views, d) * 0.02)
        self.register_buffer("pos", sinusoidal_2d(*cfg.grid, d), persistent=False)
        self.layers = nn.ModuleList(Block(d, cfg.heads, cross=True) for _ in range(cfg.decoder_layers))
        self.out = nn.ModuleList(nn.Linear(d, d) for _ in range(cfg.encoder_groups))

    def forward(self, memory: torch.Tensor, batch: int, views: int) -> list[torch.Tensor]:
        """memory (B, M, D) -> L levels of future patch tokens (B, F, V, P, D)."""
        d, f, p = self.cfg.dim, self.cfg.future, self.cfg.patches
        q = (self.q_geom + self.pos)[None, None] + self.view_emb[:views][:, None, None]
        q = q + self.time_emb[None, :, None]  # (V, F, P, D)
        x = q.permute(0, 2, 1, 3).reshape(1, views * p, f, d).expand(batch, -1, -1, -1)  # per (view, patch): F steps
        for layer in self.layers:
            x = causal_temporal_cross(layer, x, memory)
        x = x.reshape(batch, views, p, f, d).permute(0, 3, 1, 2, 4)  # (B, F, V, P, D)
        return [proj(x) for proj in self.out]


EGO_STATUS_DIM = 8
"""(v_lon, v_lat [x0.1 m/s], a_lon, a_lat [x0.1 m/s^2], one-hot command left/straight/right/unknown)."""


class PointHead(nn.Module):
    """Mini-DPT shared by current and future tokens: L levels (N, P, D) -> xyz (N, 3, H, W) and confidence."""

    out_channels = 4

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.cfg = cfg
        c = cfg.dpt_channels
        self.norms = nn.ModuleList(nn.LayerNorm(cfg.dim) for _ in range(cfg.encoder_groups))
        self.proj = nn.ModuleList(nn.Conv2d(cfg.dim, c, 1) for _ in range(cfg.encoder_groups))
        scales = [4, 2, 1][: cfg.encoder_groups]
        self.up = nn.ModuleList(nn.ConvTranspose2d(c, c, s, s) if s > 1 else nn.Identity() for s in scales)
        self.fuse = nn.ModuleList(nn.Sequential(nn.Conv2d(c, c, 3, 1, 1), nn.GELU()) for _ in range(cfg.encoder_groups))
        self.out = nn.Sequential(nn.Conv2d(c, 16, 3, 1, 1), nn.GELU(), nn.Conv2d(16, self.out_channels, 1))

    def features(self, levels: list[torch.Tensor]) -> torch.Tensor:
        """L levels (N, P, D) -> the fused full-resolution trunk features (N, dpt_channels, H, W)."""
        gh, gw = self.cfg.grid
        feats = []
        for lvl, norm, proj, up in zip(levels, self.norms, self.proj, self.up):
            grid = norm(lvl).transpose(1, 2).reshape(lvl.shape[0], -1, gh, gw)
            feats.append(up(proj(grid)))
        x = self.fuse[-1](feats[-1])  # coarse to fine
        for feat, fuse in zip(reversed(feats[:-1]), reversed(self.fuse[:-1])):
            x = fuse(F.interpolate(x, size=feat.shape[-2:], mode="bilinear", align_corners=False) + feat)
        return F.interpolate(x, size=(self.cfg.height, self.cfg.width), mode="bilinear", align_corners=False)

    def decode(self, levels: list[torch.Tensor]) -> torch.Tensor:
        """L levels (N, P, D) -> raw output maps (N, out_channels, H, W)."""
        return self.out(self.features(levels))

    def forward(self, levels: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.decode(levels)
        return inv_log(out[:, :3]), 1.0 + torch.exp(out[:, 3])


def inv_log(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.expm1(x.abs())


def log_compress(x: torch.Tensor) -> torch.Tensor:
    return torch.sign(x) * torch.log1p(x.abs())


class FutureResidualHead(nn.Module):
    """The future point maps as a correction to the ego-motion warp: from the shared trunk's features of a future
    step and that step's warp, static copy and warp coverage, a blend weight between warp and static copy per pixel,
    a residual (in the head's log-compressed space) and the confidence. The output convolution starts at zero and
    the blend at the warp (sigmoid(8) = 0.9997), so capacity goes to what the warp gets wrong: what moves."""

    GATE_BIAS = 8.0

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.net = nn.Sequential(nn.Conv2d(cfg.dpt_channels + 7, 16, 3, 1, 1), nn.GELU())
        self.out = nn.Conv2d(16, 5, 1)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)
        with torch.no_grad():
            self.out.bias[4] = self.GATE_BIAS

    def forward(
        self, features: torch.Tensor, warp: torch.Tensor, static: torch.Tensor, covered: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """features (N, C, H, W); warp, static (N, 3, H, W) points [x0.1 m]; covered (N, H, W) -> xyz, conf."""
        lw, ls = log_compress(warp), log_compress(static)
        raw = self.out(self.net(torch.cat([features, lw, ls, covered[:, None].to(features.dtype)], dim=1)))
        gate = torch.sigmoid(raw[:, 4:5])
        return inv_log(gate * lw + (1.0 - gate) * ls + raw[:, :3]), 1.0 + torch.exp(raw[:, 3])


class RGBHead(PointHead):
    """The image-space variant's decoder: the same mini-DPT trunk, RGB in [0, 1] out (N, 3, H, W)."""

    out_channels = 3

    def forward(self, levels: list[torch.Tensor]) -> torch.Tensor:
        return torch.sigmoid(self.decode(levels))


class ActionBranch(nn.Module):
    """Ego queries per (future step, view); causal temporal self-attention, then cross-attention to the history
    memory and the (stop-gradient) predicted future tokens."""

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.seeds = nn.Parameter(torch.randn(cfg.ego_tokens, d) * 0.02)
        self.time_emb = nn.Parameter(torch.randn(cfg.future, d) * 0.02)
        self.view_emb = nn.Parameter(torch.randn(cfg.views, d) * 0.02)
        self.layers = nn.ModuleList(Block(d, cfg.heads, cross=True) for _ in range(cfg.action_layers))

    def forward(self, memory: torch.Tensor, batch: int, views: int) -> torch.Tensor:
        """memory (B, M, D) -> future ego tokens (B, F, V, N_e, D)."""
        d, f, e = self.cfg.dim, self.cfg.future, self.cfg.ego_tokens
        q = self.seeds[None, None] + self.time_emb[:, None, None] + self.view_emb[None, :views, None]  # (F, V, E, D)
        x = q.permute(1, 2, 0, 3).reshape(1, views * e, f, d).expand(batch, -1, -1, -1)  # per (view, seed): F steps
        for layer in self.layers:
            x = causal_temporal_cross(layer, x, memory)
        return x.reshape(batch, views, e, f, d).permute(0, 3, 1, 2, 4)  # (B, F, V, E, D)


class TrajectoryHead(nn.Module):
    """Causal (frame-level) transformer over history and future ego tokens, then one learned query -> F x 3."""

    def __init__(self, cfg: GeoWAMConfig):
        super().__init__()
        self.cfg = cfg
        d = cfg.dim
        self.time_emb = nn.Parameter(torch.randn(cfg.history + cfg.future, d) * 0.02)
        self.blocks = nn.ModuleList(Block(d, cfg.heads) for _ in range(2))
        self.query = nn.Parameter(torch.randn(1, d) * 0.02)
        self.readout = Block(d, cfg.heads, cross=True)
        self.mlp = nn.Sequential(nn.LayerNorm(d), nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, cfg.future * 3))

    def forward(
        self, history_ego: torch.Tensor, future_ego: torch.Tensor | None, status: torch.Tensor | None = None
    ) -> torch.Tensor:
        """history_ego (B, K, V, E, D), future_ego (B, F, V, E, D) or None, status token (B, 1, D) or None -> (B, F, 3)."""
        b, k, v, e, d = history_ego.shape
        frames = [history_ego + self.time_emb[None, :k, None, None]]
        if future_ego is not None:
            frames.append(future_ego + self.time_emb[None, k : k + future_ego.shape[1], None, None])
        x = torch.cat(frames, dim=1)
        t = x.shape[1]
        x = x.reshape(b, t * v * e, d)
        mask = causal_frame_mask(t, v * e, x.device)
        for block in self.blocks:
            x = block(x, mask=mask)
        query = self.query.expand(b, -1, -1)
        if status is not None:
            query = query + status
            x = torch.cat([x, status], dim=1)
        out = self.readout(query, memory=x)
        return self.mlp(out[:, 0]).reshape(b, self.cfg.future, 3)


class GeoWAM(nn.Module):
    def __init__(self, cfg: GeoWAMConfig = GeoWAMConfig()):
        super().__init__()
        self.cfg = cfg
        self.encoder = GeometryEncoder(cfg)
        self.decoder = FutureGeometryDecoder(cfg) if cfg.use_future_geometry else None
        self.point_head = PointHead(cfg)
        self.rgb_head = RGBHead(cfg) if cfg.use_future_geometry and cfg.future_target == "rgb" else None
        self.future_head = (
            FutureResidualHead(cfg)
            if cfg.use_future_geometry and cfg.future_target == "geometry" and cfg.future_residual
            else None
        )
        rots, origins = CameraRig().extrinsics()  # the core rig's first `views` cameras render GeoWAM's inputs
        self.register_buffer("cam_rotations", torch.from_numpy(rots[: cfg.views]).float(), persistent=False)
        self.register_buffer("cam_origins", torch.from_numpy(origins[: cfg.views]).float(), persistent=False)
        self.focal_px = CameraRig(width=cfg.width, height=cfg.height).focal_px()
        self.status = (
            nn.Sequential(nn.Linear(EGO_STATUS_DIM, cfg.dim), nn.GELU(), nn.Linear(cfg.dim, cfg.dim))
            if cfg.use_ego_status
            else None
        )
        self.action = ActionBranch(cfg)
        self.trajectory = TrajectoryHead(cfg)
        self.pose_head = nn.Sequential(
            nn.LayerNorm(cfg.dim), nn.Linear(cfg.dim, cfg.dim), nn.GELU(), nn.Linear(cfg.dim, 3)
        )

    def forward(
        self,
        images: torch.Tensor,
        ego_status: torch.Tensor | None = None,
        decode_points: bool = True,
        future_steps: list[int] | None = None,
        future_poses: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """images (B, K, V, 3, H, W) in [0, 1]; ego_status (B, 8) (see ``EGO_STATUS_DIM``), required when
        ``cfg.use_ego_status``. Returns trajectory (B, F, 3) [x0.1 m, rad], relative poses (B, K-1, 3), current
        point maps (B, K, V, 3, H, W) + confidence, future tokens per level (B, F, V, P, D) and future point maps
        (B, F', V, 3, H, W) + confidence (or, for ``future_target="rgb"``, future images (B, F', V, 3, H, W)) of the
        ``future_steps`` (default all F; indices 0 .. F-1, listed in ``out["future_decoded"]``). With
        ``cfg.future_residual`` the future points correct the ego-motion warp of the current prediction by
        ``future_poses`` (B, F, 3) (the ego poses at t + k in the ego frame at t, x0.1 m and rad, as the trajectory):
        the true motion in training, by default the model's own plan; the warp is ``out["future_warp"]``."""
        cfg = self.cfg
        b, k, v = images.shape[:3]
        if (k, v) != (cfg.history, cfg.views) or images.shape[-2:] != (cfg.height, cfg.width):
            raise ValueError(
                f"GeoWAM: images of shape {tuple(images.shape)}, expected (B, {cfg.history}, {cfg.views}, 3, "
                f"{cfg.height}, {cfg.width}) for this checkpoint"
            )
        status = None
        if self.status is not None:
            if ego_status is None or ego_status.shape != (b, EGO_STATUS_DIM):
                found = None if ego_status is None else tuple(ego_status.shape)
                raise ValueError(f"GeoWAM: ego_status {found}, expected ({b}, {EGO_STATUS_DIM}) for this checkpoint")
            status = self.status(ego_status)[:, None]
        e = cfg.ego_tokens
        levels = self.encoder(images)
        deepest = levels[-1]
        memory = deepest.reshape(b, -1, cfg.dim)
        out: dict[str, torch.Tensor] = {"levels": levels}
        if decode_points:
            cur = [lvl[:, :, :, e:].reshape(b * k * v, cfg.patches, cfg.dim) for lvl in levels]
            xyz, conf = self.point_head(cur)
            out["points"], out["conf"] = (
                xyz.reshape(b, k, v, 3, cfg.height, cfg.width),
                conf.reshape(b, k, v, cfg.height, cfg.width),
            )
        action_memory = memory
        if self.decoder is not None:
            future = self.decoder(memory, b, v)
            out["future_tokens"] = future
            predicted = future[-1].reshape(b, -1, cfg.dim)
            if cfg.stop_gradient:
                predicted = predicted.detach()
            action_memory = torch.cat([memory, predicted], dim=1)
        if status is not None:
            action_memory = torch.cat([action_memory, status], dim=1)
        future_ego = self.action(action_memory, b, v)
        out["trajectory"] = self.trajectory(deepest[:, :, :, :e], future_ego, status)
        pose_tokens = deepest[:, 1:, :, 0].mean(dim=2)  # view-averaged `pose` token of frames 1 .. K-1
        out["relative_pose"] = self.pose_head(pose_tokens)
        if self.decoder is not None and decode_points:
            self.decode_future(out, future_steps, future_poses)
        return out

    def decode_future(
        self, out: dict, future_steps: list[int] | None = None, future_poses: torch.Tensor | None = None
    ) -> None:
        """Adds the future maps of ``future_steps`` to ``out`` (a forward's result, points decoded), warped by
        ``future_poses`` where the checkpoint forecasts a warp correction: decoding again by other poses costs the
        decoder, not the encoder and action branch."""
        cfg = self.cfg
        future = out["future_tokens"]
        b, v = future[0].shape[0], future[0].shape[2]
        steps = list(range(cfg.future)) if future_steps is None else list(future_steps)
        out["future_decoded"] = steps
        fl = [lvl[:, steps].reshape(b * len(steps) * v, cfg.patches, cfg.dim) for lvl in future]
        shape = (b, len(steps), v, 3, cfg.height, cfg.width)
        if self.rgb_head is not None:
            out["future_rgb"] = self.rgb_head(fl).reshape(shape)
            return
        if self.future_head is None:
            xyz, conf = self.point_head(fl)
        else:
            poses = (out["trajectory"] if future_poses is None else future_poses).detach()[:, steps].float()
            metric = torch.cat([poses[..., :2] / SCALE, poses[..., 2:]], dim=-1)
            now = out["points"][:, -1].detach().permute(0, 1, 3, 4, 2) / SCALE  # (B, V, H, W, 3) [m]
            warp, covered = ego_warp(now, metric, self.cam_rotations, self.cam_origins, self.focal_px)
            warp = (warp * SCALE).permute(0, 1, 2, 5, 3, 4).reshape(-1, 3, cfg.height, cfg.width)
            static = out["points"][:, -1].detach()[:, None].expand(shape).reshape(-1, 3, cfg.height, cfg.width)
            out["future_warp"] = warp.reshape(shape)
            xyz, conf = self.future_head(
                self.point_head.features(fl), warp, static, covered.reshape(-1, cfg.height, cfg.width)
            )
        out["future_points"] = xyz.reshape(shape)
        out["future_conf"] = conf.reshape(b, len(steps), v, cfg.height, cfg.width)

    def encode_targets(self, windows: torch.Tensor) -> list[torch.Tensor]:
        """Distillation targets: the encoder's patch tokens of the last frame of each K-frame window, without
        gradient (windows (B, F, K, V, 3, H, W) -> L levels of (B, F, V, P, D))."""
        b, f = windows.shape[:2]
        with torch.no_grad():
            levels = self.encoder(windows.flatten(0, 1))
        e = self.cfg.ego_tokens
        return [lvl[:, -1, :, e:].reshape(b, f, lvl.shape[2], self.cfg.patches, self.cfg.dim) for lvl in levels]
