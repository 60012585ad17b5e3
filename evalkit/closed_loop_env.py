"""Public entry point of ``evalkit/ClosedLoop-v0``: ``import evalkit.closed_loop_env`` registers the environment.

The environment itself lives in :mod:`evalkit.sim.closed_loop_env`; this module keeps the import path users write
stable.
"""

from evalkit.sim.closed_loop_env import ENV_ID, ClosedLoopEnv

__all__ = ["ENV_ID", "ClosedLoopEnv"]
