"""Scene format, scene generators on highway-env and the built-in splits (layer 2: imports only evalkit.core)."""
