"""Which GeoWAM training configuration a user means: a YAML file or a shipped one by name, plus overrides."""

from __future__ import annotations

from pathlib import Path

import yaml

from evalkit.agents.geowam.settings import GeoWAMConfig, TrainConfig
from evalkit.agents.geowam.variants import variant_checkpoint, variant_overrides

SHIPPED = Path(__file__).resolve().parent / "configs"
DEFAULT_OUTPUT = Path("runs/geowam-m64")


def config_path(config: str) -> Path:
    """``config`` as a file, or the shipped config of that name (m64, ablation); the error lists them."""
    path = Path(config)
    if path.is_file():
        return path
    if (SHIPPED / f"{config}.yaml").is_file():
        return SHIPPED / f"{config}.yaml"
    names = ", ".join(sorted(p.stem for p in SHIPPED.glob("*.yaml")))
    raise ValueError(f"--config {config}: no such file (shipped configs: {names})")


def train_config(
    config: str | None = None, steps: int | None = None, variant: str | None = None, seed: int | None = None
) -> TrainConfig:
    """The TrainConfig of a YAML file of its fields (``config``), with ``steps``, ``seed`` and a variant's model
    overrides on top; every error names the file and the key."""
    overrides: dict = {}
    where = "training config"
    if config:
        path = config_path(config)
        where = str(path)
        try:
            doc = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ValueError(f"{path}: not valid YAML ({exc})") from None
        if not isinstance(doc, dict):
            raise ValueError(f"{path}: expected a mapping of TrainConfig fields")
        fields = set(TrainConfig.__dataclass_fields__)
        unknown = sorted(set(doc) - fields)
        if unknown:
            raise ValueError(f"{path}: unknown key(s) {', '.join(unknown)}; expected {', '.join(sorted(fields))}")
        overrides.update(doc)
    if steps is not None:
        overrides["steps"] = steps
    if seed is not None:
        overrides["seed"] = seed
    if variant:
        overrides["model"] = {**overrides.get("model", {}), **variant_overrides(variant)}
    try:
        cfg = TrainConfig(**overrides)
        GeoWAMConfig(**cfg.model)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{where}: {exc}") from None
    return cfg


def output_path(out: str | None = None, variant: str | None = None, seed: int | None = None) -> Path:
    """Where a training run writes its checkpoint (without extension): ``out``, else the variant's place of that
    seed (where ``--param variant=NAME --param seed=K`` finds it), else ``runs/geowam-m64``."""
    if out:
        return Path(out)
    return variant_checkpoint(variant, seed or 0) if variant else DEFAULT_OUTPUT
