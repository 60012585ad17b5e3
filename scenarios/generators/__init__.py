"""Scene generators: highway-env worlds per scenario family, driven into logs and cut into scenes."""
