"""GeoWAM as an evalkit agent: 3 history frames x 4 camera views in, 8 poses out."""

from __future__ import annotations

import numpy as np

from agents.base import Agent, AgentInput, SensorConfig
from agents.geowam.data import SCALE
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory


class GeoWAMAgent(Agent):
    """Sees only its cameras (3 frames at 2 Hz, 4 views of 32 x 64); loads ``checkpoint`` in ``initialize()``."""

    def __init__(self, checkpoint: str | None = None, threads: int = 1):
        self.checkpoint, self.threads = checkpoint, int(threads)
        self.model = None

    def name(self) -> str:
        return "geowam"

    def sensor_config(self) -> SensorConfig:
        return SensorConfig(cameras=("cam0", "cam1", "cam2", "cam3"), history_frames=3)

    def initialize(self) -> None:
        import torch

        from agents.geowam.train import DEFAULT_CHECKPOINT, load_checkpoint

        torch.set_num_threads(self.threads)
        self.model = load_checkpoint(self.checkpoint or DEFAULT_CHECKPOINT)

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        import torch

        if self.model is None:
            self.initialize()
        rgb = np.stack([frame.rgb for frame in agent_input.cameras])  # (K, V, H, W, 3)
        images = torch.from_numpy(rgb).float().div_(255.0).permute(0, 1, 4, 2, 3)[None]
        from agents.geowam.model import flush_denormals

        with torch.no_grad(), flush_denormals():
            traj = self.model(images, decode_points=False)["trajectory"][0].numpy().astype(np.float64)
        traj[:, :2] /= SCALE
        return Trajectory(traj)
