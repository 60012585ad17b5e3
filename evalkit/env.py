"""Public entry point of ``evalkit/PseudoSim-v0``: ``import evalkit.env`` registers the environment with gymnasium.

The environment itself lives in :mod:`evalkit.sim.env`; this module keeps the import path users write
(``gym.make("evalkit.env:evalkit/PseudoSim-v0")``) stable.
"""

from evalkit.sim.env import ENV_ID, PlanFailure, PseudoSimEnv

__all__ = ["ENV_ID", "PlanFailure", "PseudoSimEnv"]
