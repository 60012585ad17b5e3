"""evalkit: pseudo-closed-loop evaluation of driving planners with NAVSIM's EPDMS on highway-env worlds."""

__version__ = "0.1.0"
