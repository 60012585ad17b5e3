"""NAVSIM's EgoStatusMLPAgent (``docs/spec.md`` §5.2): the current velocity, acceleration and driving
command -> MLP 8 -> 512 -> 512 -> 512 -> 24 (ReLU) -> 8 poses x (x, y, heading); L1 to the logged future, Adam 1e-4.

It sees no sensors and nothing privileged: only the ego status of the current frame. A blind planner that still
scores well on NAVSIM because most driving continues what the ego is doing; it brackets the camera agents from below.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from evalkit.agents.base import Agent, AgentInput
from evalkit.agents.checkpoint_io import CheckpointError, checkpoint_stem, read_checkpoint, save_checkpoint
from evalkit.core.checks import require_int, require_number
from evalkit.core.scene import Scene
from evalkit.core.types import Trajectory

CHECKPOINT_FORMAT = "evalkit.ego-mlp-checkpoint"
CHECKPOINT_VERSION = 1
DEFAULT_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "ego-mlp"
HOW_TO_TRAIN = "train one with `evalkit train ego-mlp` or pass checkpoint=PATH"
HIDDEN = 512


def ego_features(velocity: np.ndarray, acceleration: np.ndarray, command_one_hot: np.ndarray) -> np.ndarray:
    """(8,) [vx, vy [m/s], ax, ay [m/s^2] in the ego body frame, one-hot command left/straight/right/unknown],
    unscaled, as NAVSIM feeds it."""
    return np.concatenate([velocity, acceleration, command_one_hot]).astype(np.float32)


def scene_features(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(features (8,), target poses (8, 3) in the ego rear-axle frame [m, m, rad]) of one training scene."""
    ego = scene.ego
    return (
        ego_features(ego.history_velocity[-1], ego.history_acceleration[-1], ego.driving_command.one_hot),
        ego.future_poses.astype(np.float32),
    )


def build_mlp():
    from torch import nn

    return nn.Sequential(
        nn.Linear(8, HIDDEN),
        nn.ReLU(),
        nn.Linear(HIDDEN, HIDDEN),
        nn.ReLU(),
        nn.Linear(HIDDEN, HIDDEN),
        nn.ReLU(),
        nn.Linear(HIDDEN, 24),
    )


@dataclass(frozen=True)
class EgoMLPTrainConfig:
    steps: int = 4000
    batch: int = 64
    lr: float = 1e-4
    seed: int = 0

    def __post_init__(self):
        require_int("steps", self.steps, minimum=1)
        require_int("batch", self.batch, minimum=1)
        require_number("lr", self.lr, positive=True)
        require_int("seed", self.seed)


def train_ego_mlp(
    features: np.ndarray, targets: np.ndarray, cfg: EgoMLPTrainConfig, out: Path | str, progress=None
) -> dict:
    """Fit the MLP to ``features`` (N, 8) -> ``targets`` (N, 8, 3) and write checkpoint ``out``."""
    import torch

    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    model = build_mlp()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    x_all, y_all = torch.from_numpy(features), torch.from_numpy(targets.reshape(len(targets), -1))
    start, losses = time.perf_counter(), []
    for step in range(cfg.steps):
        idx = torch.from_numpy(rng.choice(len(x_all), size=min(cfg.batch, len(x_all)), replace=False))
        loss = (model(x_all[idx]) - y_all[idx]).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
        if progress:
            progress(step + 1, cfg.steps, losses[-1])
    with torch.no_grad():
        full = float((model(x_all) - y_all).abs().mean())
    metrics = {
        "train_seconds": time.perf_counter() - start,
        "samples": len(x_all),
        "l1_last_100": float(np.mean(losses[-100:])),
        "l1_train_set": full,
    }
    meta = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "hidden": HIDDEN,
        "train": asdict(cfg),
        "metrics": metrics,
    }
    save_checkpoint(out, model.state_dict(), meta)
    return metrics


def load_ego_mlp(path: Path | str = DEFAULT_CHECKPOINT):
    weights, _ = read_checkpoint(path, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, "ego-mlp", HOW_TO_TRAIN)
    model = build_mlp()
    try:
        model.load_state_dict(weights)
    except RuntimeError as exc:
        raise CheckpointError(
            f"{checkpoint_stem(path)}: incompatible with this ego-mlp ({exc}); {HOW_TO_TRAIN}"
        ) from None
    return model.eval()


class EgoMLPAgent(Agent):
    """Sees the current ego status only (no sensors, nothing privileged). Expected band: above constant velocity,
    below the human log (it cannot see other agents, lights or the road)."""

    def __init__(self, checkpoint: str | None = None):
        self.checkpoint = Path(checkpoint) if checkpoint else DEFAULT_CHECKPOINT
        self.model = None

    def name(self) -> str:
        return "ego-mlp"

    def initialize(self) -> None:
        self.model = load_ego_mlp(self.checkpoint)

    def compute_trajectory(self, agent_input: AgentInput, scene: Scene | None = None) -> Trajectory:
        import torch

        if self.model is None:
            self.initialize()
        now = agent_input.current
        x = torch.from_numpy(ego_features(now.velocity, now.acceleration, now.driving_command))[None]
        with torch.no_grad():
            poses = self.model(x)[0].numpy().astype(np.float64).reshape(8, 3)
        return Trajectory(poses)
