"""evalkit: pseudo-closed-loop evaluation of driving planners with NAVSIM's EPDMS on highway-env worlds.

Importing the package imports nothing else, so ``import evalkit.core...`` loads the core alone. The gymnasium
environment ``evalkit/PseudoSim-v0`` is registered by :mod:`evalkit.env` (``import evalkit.env``, or
``gym.make("evalkit.env:evalkit/PseudoSim-v0")``, which imports it).
"""

__version__ = "0.2.0"
