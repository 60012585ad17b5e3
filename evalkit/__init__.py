"""evalkit: pseudo-closed-loop evaluation of driving planners with NAVSIM's EPDMS on highway-env worlds."""

__version__ = "0.1.0"


def _register_envs() -> None:
    # A string entry point: registering imports nothing heavy, and gym.make loads evalkit.env on first use.
    import gymnasium as gym

    if "evalkit/PseudoSim-v0" not in gym.registry:
        gym.register(id="evalkit/PseudoSim-v0", entry_point="evalkit.env:PseudoSimEnv")


_register_envs()
