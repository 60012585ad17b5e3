"""Layer 1: the types every package shares (scene, ego state, trajectory, frames, constants) and the world: the
highway-env bridge (``highway/``, the one place highway-env's y-down frame is converted), NAVSIM's tracker, the
background traffic and the camera rendering (``sensors/``). Imports nothing of evalkit outside ``evalkit.core``, so
it can be read, tested and reused alone."""
