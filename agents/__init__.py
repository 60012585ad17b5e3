"""Agent API, baselines and GeoWAM (layer 2). The agent interface lands with the protocol issue."""
