"""The environment a :class:`~evalkit.config.RunConfig` plays, built in one place for the runner and every worker."""

from __future__ import annotations

from evalkit.config import EvalMode, RunConfig
from evalkit.sim.env import PseudoSimEnv


def make_env(cfg: RunConfig, split_dir: str, cameras: int = 0) -> PseudoSimEnv:
    """``cfg``'s environment over the split at ``split_dir``: a :class:`~evalkit.sim.closed_loop_env.ClosedLoopEnv`
    for a closed-loop run, else a :class:`~evalkit.sim.env.PseudoSimEnv`. ``cameras``: how many history frames of
    camera images the agent reads (0: none rendered)."""
    if cfg.mode is EvalMode.CLOSED_LOOP:
        from evalkit.sim.closed_loop_env import ClosedLoopEnv

        return ClosedLoopEnv(
            cfg.split,
            cfg.traffic,
            cfg.human_filter,
            split_dir=split_dir,
            cameras=cameras,
            frame_cache=cfg.frame_cache,
            horizon_s=cfg.horizon_s,
            replan_hz=cfg.replan_hz,
        )
    return PseudoSimEnv(
        cfg.split,
        cfg.stages,
        cfg.traffic,
        cfg.human_filter,
        split_dir=split_dir,
        mode=cfg.mode,
        cameras=cameras,
        kernel_sigma_squared_m2=cfg.kernel_sigma_squared_m2,
        frame_cache=cfg.frame_cache,
        metric=cfg.metric,
    )
