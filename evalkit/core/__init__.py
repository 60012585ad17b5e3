"""Layer 1: the types every package shares and the world (highway-env bridge, NAVSIM tracker, traffic)."""
