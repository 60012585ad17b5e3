"""GeoWAM as an evalkit agent: K history frames x V camera views (+ the ego status) in, 8 poses out."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from evalkit.agents.base import Agent, AgentInput, SensorConfig
from evalkit.agents.geowam.data import SCALE, ego_status_vector
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory


class GeoWAMAgent(Agent):
    """Sees its cameras (by default 3 frames at 2 Hz, 4 views of 32 x 64) and the current ego status; not
    privileged. Expected band (shipped checkpoint v2, on the curated gen-7 splits): EPDMS about 24 on navhard-mini,
    23 on navhard and 46 on navtest: above constant velocity, level with the ego MLP, below PDM-Closed.

    ``checkpoint``: a path (without extension); ``variant``: a name of :data:`evalkit.agents.geowam.variants.VARIANTS`
    (shipped, or trained with ``evalkit train geowam --variant NAME``) and ``seed`` which of its retrained
    checkpoints; neither: the shipped checkpoint."""

    def __init__(
        self, checkpoint: str | None = None, variant: str | None = None, threads: int = 1, seed: int | None = None
    ):
        from evalkit.agents.geowam.variants import resolve_checkpoint

        self.seed = None if seed is None else int(seed)
        self.checkpoint = resolve_checkpoint(checkpoint, variant, self.seed)
        self.variant = variant or ("geowam" if not checkpoint else Path(checkpoint).name)
        self.threads = int(threads)
        self.model = None
        self._model_cfg = self._read_config()

    def _read_config(self) -> dict:
        from evalkit.agents.geowam.train import HOW_TO_TRAIN, CheckpointError
        from evalkit.agents.geowam.variants import VARIANTS

        meta = Path(str(self.checkpoint).removesuffix(".safetensors").removesuffix(".json") + ".json")
        if not meta.is_file():
            seed = "" if self.seed is None else f" --seed {self.seed}"
            how = (
                f"train it with `evalkit train geowam --variant {self.variant}{seed}`"
                if self.variant in VARIANTS and (self.variant != "geowam" or seed)
                else HOW_TO_TRAIN
            )
            raise CheckpointError(f"no GeoWAM checkpoint at {self.checkpoint}(.safetensors/.json); {how}")
        try:
            doc = json.loads(meta.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
            raise CheckpointError(
                f"{meta}: not a GeoWAM checkpoint's JSON ({type(exc).__name__}: {exc}); {HOW_TO_TRAIN}"
            ) from None
        model = doc.get("model", {}) if isinstance(doc, dict) else None
        if not isinstance(model, dict):
            raise CheckpointError(f"{meta}: field 'model': expected a mapping of GeoWAMConfig fields; {HOW_TO_TRAIN}")
        return model

    def name(self) -> str:
        seed = "" if self.seed is None else f",seed={self.seed}"
        return "geowam" if self.variant == "geowam" and not seed else f"geowam[{self.variant}{seed}]"

    def sensor_config(self) -> SensorConfig:
        views, history = int(self._model_cfg.get("views", 4)), int(self._model_cfg.get("history", 3))
        return SensorConfig(cameras=tuple(f"cam{i}" for i in range(views)), history_frames=history)

    def initialize(self) -> None:
        import torch

        from evalkit.agents.geowam.train import load_checkpoint

        torch.set_num_threads(self.threads)
        self.model = load_checkpoint(self.checkpoint)

    def _inputs(self, agent_input: AgentInput):
        import torch

        cfg = self.model.cfg
        frames = agent_input.cameras[-cfg.history :]
        if len(frames) < cfg.history:
            raise ValueError(f"geowam: {len(frames)} camera frames in the agent input, expected {cfg.history}")
        rgb = np.stack([frame.rgb[: cfg.views] for frame in frames])  # (K, V, H, W, 3)
        images = torch.from_numpy(rgb).float().div_(255.0).permute(0, 1, 4, 2, 3)[None]
        now = agent_input.current
        status = torch.from_numpy(ego_status_vector(now.velocity, now.acceleration, now.driving_command))[None]
        return images, status if cfg.use_ego_status else None

    def forecast(self, agent_input: AgentInput) -> dict | None:
        """The predicted future point maps {"points": (F, V, H, W, 3)} [m], each in the ego frame of its own future
        0.5 s step (for recordings); None for a model without a geometry forecast."""
        import torch

        from evalkit.agents.geowam.model import flush_denormals

        if self.model is None:
            self.initialize()
        with torch.no_grad(), flush_denormals():
            out = self.model(*self._inputs(agent_input))
        if "future_points" not in out:
            return None
        return {"points": out["future_points"][0].permute(0, 1, 3, 4, 2).numpy().astype(np.float64) / SCALE}

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        import torch

        from evalkit.agents.geowam.model import flush_denormals

        if self.model is None:
            self.initialize()
        with torch.no_grad(), flush_denormals():
            traj = (
                self.model(*self._inputs(agent_input), decode_points=False)["trajectory"][0].numpy().astype(np.float64)
            )
        traj[:, :2] /= SCALE
        return Trajectory(traj)
